import numpy as np
import pytest

from tram.agents.paper_d.scripted import AlwaysTakeWay, AlwaysYield, TimeGapRule
from tram.contract.agent import Agent
from tram.sim.paper_d.observation import layout_for_mode

LAYOUT = layout_for_mode("observed", 4)


def obs_row(p_int, v_ego, cars, t_stop=0.0):
    """Hand-made D.12 vector: cars = [(p_hat, v_hat), ...], padded with -1."""
    row = [p_int + 13.5, p_int, v_ego, t_stop]
    for n in range(4):
        row += list(cars[n]) if n < len(cars) else [-1.0, -1.0]
    return np.array(row, dtype=np.float32)


def test_protocol_and_constant_agents():
    obs = np.stack([obs_row(20, 5, [(20, 5)]), obs_row(5, 0, [])])
    for cls, action in [(AlwaysTakeWay, 0), (AlwaysYield, 1)]:
        agent = cls(LAYOUT)
        assert isinstance(agent, Agent) and agent.observation == "observed" and agent.name
        agent.reset(np.ones(2, bool), obs, {})
        a = agent.act(obs, {})
        assert a.dtype == np.int64 and a.shape == (2,) and np.all(a == action)
    with pytest.raises(TypeError):
        AlwaysYield(LAYOUT, margin=1.0)


def test_time_gap_rule_on_hand_made_observations():
    agent = TimeGapRule(LAYOUT, margin=1.0)
    assert isinstance(agent, Agent)
    zone = 3.5 + 4.0
    obs = np.stack(
        [
            obs_row(20, 5, []),  # 0: empty road -> take way
            obs_row(20, 5, [(20, 5)]),  # 1: same arrival time -> yield
            obs_row(20, 5, [(60, 5)]),  # 2: car arrives 8 s later (ego leaves at 5.5 s) -> go
            obs_row(20, 5, [(50, 5)]),  # 3: car at 10 s, ego window + 1 s margin ends 6.5 s: go
            obs_row(20, 5, [(34, 5)]),  # 4: car enters at 6.8 s - inside ego's margin? no -> go
            obs_row(20, 5, [(31, 5)]),  # 5: car enters at 6.2 s < 6.5 s -> yield
            obs_row(20, 5, [(-2, 5)]),  # 6: car inside the zone now, leaves at 1.1 s < 3 s -> go
            obs_row(3, 5, [(-2, 0.0)]),  # 7: car stuck in the zone -> yield
            obs_row(20, 5, [(5, 0.0)]),  # 8: car standing before the zone -> go
            obs_row(-1, 5, [(1, 5)]),  # 9: ego already in the zone -> keep going
            obs_row(20, 5, [(-zone - 1, 5), (60, 6)]),  # 10: car already through, other far -> go
            obs_row(10, 0, [(40, 5)]),  # 11: ego standing: assumed 1 m/s, window to 18.5 s -> yield
        ]
    )
    expected = [0, 1, 0, 0, 0, 1, 0, 1, 0, 0, 0, 1]
    np.testing.assert_array_equal(agent.act(obs, {}), expected)
    # a larger margin turns a marginal gap into a yield
    np.testing.assert_array_equal(TimeGapRule(LAYOUT, margin=3.0).act(obs[[4]], {}), [1])
