"""A Fig. 6-like strip of one episode: the intersection at several decision steps and, per car,
the filter's take-way / yield probabilities (Paper D section 5.2).

`collect_episode` rolls one episode out with a belief agent (tram.agents.paper_d.belief_agents) and
returns its frames; `render_episode(frames, path)` draws them (PNG or PDF by the suffix).
Geometry as the simulator: ego drives left to right on the horizontal lane, the crossing cars
top to bottom; positions are distances of the front bumper to the near edge of the zone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

ACTION_COLORS = {0: "tab:green", 1: "tab:red"}  # take way / yield, as Fig. 7


@dataclass
class CarFrame:
    label: int  # car number in order of first appearance in the episode (Fig. 6's ids)
    p: float  # m, true position (distance of the front bumper to the zone)
    p_yield: float  # filter's P(yield) (D.19)
    true_yield: bool


@dataclass
class Frame:
    t: float  # s, episode time of the observation
    ego_p: float  # m, ego's distance to the zone
    action: int  # the action chosen at this observation (0 take way, 1 yield)
    cars: list[CarFrame] = field(default_factory=list)


def collect_episode(
    agent: Any, env_params: Any = None, seed: int = 0, episode: int = 0, max_steps: int = 40
) -> tuple[list[Frame], int]:
    """Roll out episode `episode` of (seed, env_params) with a belief agent on one environment.
    Returns (frames, outcome code)."""
    from tram.sim.paper_d.vector_env import IntersectionVecEnv

    env = IntersectionVecEnv(env_params, 1, seed=seed, observation="observed")
    obs, info = env.reset(seed=seed, options={"episode_start": episode})
    agent.reset(np.ones(1, bool), obs, info)
    labels: dict[int, int] = {}
    frames: list[Frame] = []
    t, outcome = 0.0, 0
    L = env.layout
    for _ in range(max_steps):
        action = int(agent.act(obs, info)[0])
        pf = agent.filter
        p_yield = pf.marginal()[0]
        oracle = np.asarray(info["oracle_obs"])[0]
        cars_true = oracle[L.ego_dim :].reshape(L.n_cars, 4)
        fr = Frame(t=t, ego_p=float(oracle[1]), action=action)
        ids = np.asarray(info["car_id"])[0]
        for n in np.nonzero(np.asarray(info["car_mask"])[0])[0]:
            cid = int(ids[n])
            labels.setdefault(cid, len(labels) + 1)
            j = int(np.nonzero(pf.state.ids[0] == cid)[0][0])  # the filter's slot of this car
            # oracle_obs shares the observation's slot order (tram.sim.paper_d.observation.observe)
            fr.cars.append(
                CarFrame(
                    labels[cid],
                    float(cars_true[n, 0]),
                    float(p_yield[j]),
                    bool(np.asarray(info["intention"])[0, n] == 1),
                )
            )
        frames.append(fr)
        obs, _, term, trunc, info = env.step(np.array([action]))
        t = float(info["episode_time"][0])
        if term[0] or trunc[0]:
            outcome = int(info["outcome"][0])
            break
    env.close()
    return frames, outcome


def render_episode(
    frames: Sequence[Frame],
    path: str | Path,
    n_panels: int = 6,
    lane_width: float = 3.5,
    car_length: float = 4.0,
    view: float = 40.0,
    title: str | None = None,
) -> Path:
    """Draw up to `n_panels` evenly spaced frames: intersection on top, intention bars below."""
    if not frames:
        raise ValueError("no frames to render")
    pick = np.unique(
        np.linspace(0, len(frames) - 1, min(n_panels, len(frames))).round().astype(int)
    )
    fig, axes = plt.subplots(
        2,
        len(pick),
        figsize=(2.6 * len(pick), 5.2),
        squeeze=False,
        gridspec_kw={"height_ratios": [3, 1.4]},
    )
    W = lane_width
    for col, i in enumerate(pick):
        fr = frames[i]
        ax = axes[0, col]
        ax.add_patch(
            Rectangle((-view, 0), 2 * view + W, W, color="0.85")
        )  # ego's lane (horizontal)
        ax.add_patch(
            Rectangle((0, -view), W, 2 * view + W, color="0.85")
        )  # crossing lane (vertical)
        # ego: front bumper at x = -ego_p, length car_length, driving +x
        ax.add_patch(
            Rectangle(
                (-fr.ego_p - car_length, 0.4),
                car_length,
                W - 0.8,
                color=ACTION_COLORS.get(fr.action, "k"),
            )
        )
        for c in fr.cars:  # crossing car: front bumper at y = W + p, driving -y
            y = W + c.p
            color = "tab:purple" if c.true_yield else "tab:blue"
            ax.add_patch(Rectangle((0.4, y), W - 0.8, car_length, color=color))
            ax.text(
                W + 0.8, y + car_length / 2, str(c.label), fontsize=8, va="center", clip_on=True
            )
        ax.set_xlim(-view, view / 2)
        ax.set_ylim(-view / 2, view)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {fr.t:.0f} s", fontsize=9)
        bx = axes[1, col]
        cars = sorted(fr.cars, key=lambda c: c.label)
        for k, c in enumerate(cars):
            bx.bar(3 * k, 1.0 - c.p_yield, color=f"C{c.label % 10}", alpha=0.9)
            bx.bar(3 * k + 1, c.p_yield, color=f"C{c.label % 10}", alpha=0.5, hatch="//")
            bx.text(3 * k, -0.12, "T", ha="center", fontsize=7)
            bx.text(3 * k + 1, -0.12, "Y", ha="center", fontsize=7)
            bx.text(3 * k + 0.5, 1.03, str(c.label), ha="center", fontsize=7)
        bx.set_ylim(-0.2, 1.15)
        bx.set_xlim(-1, max(3 * len(cars) - 1, 2))
        bx.set_xticks([])
        bx.set_yticks([0, 0.5, 1] if col == 0 else [])
    fig.suptitle(
        title
        or "ego: green = take way, red = yield; cars: blue = truly take way, purple = truly yield",
        fontsize=9,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
