"""The Fig. 6-like episode strip renders a PNG from a belief agent's rollout."""

from __future__ import annotations

import numpy as np

from tram.agents.paper_d.belief_agents import QMDPIEAgent
from tram.report.paper_d.episode_strip import collect_episode, render_episode
from tram.sim.paper_d.observation import layout_for_mode


class _ConstQ:
    """Stands in for the Oracle DQN: always prefers take way."""

    def q_values(self, obs):
        return np.tile([1.0, 0.0], (len(obs), 1))


def test_collect_and_render(tmp_path):
    agent = QMDPIEAgent(_ConstQ(), layout_for_mode("observed", 4), zeta_threshold=0.9)
    frames, outcome = collect_episode(agent, None, seed=3, episode=2, max_steps=30)
    assert frames and outcome != 0
    assert frames[0].t == 0.0 and all(abs(c.p_yield - 0.5) < 1e-9 for c in frames[0].cars)
    assert all(0.0 <= c.p_yield <= 1.0 for f in frames for c in f.cars)
    out = render_episode(frames, tmp_path / "strip.png")
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"
