"""The numbers behind Paper C's figures, from the database and from replayed episodes.

Learning curves (Figs. 4-5) are the metrics the training runs of an experiment's plan stored at
each evaluation (`tram.report.curves`). Out-of-distribution results (Fig. 7) are the evaluation
runs `tram eval --ood-speed` planned for that plan's trained checkpoints. Per-step c_v traces
(Figs. 6 and 8) are not stored: an episode is a function of (episode seed, episode index) only,
and the trained agent acts deterministically, so the report replays the episode from the
checkpoint.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from sqlalchemy import select

from tram.errors import TramError
from tram.report.tables import _chunks
from tram.store.models import Episode, Run

# --- evaluation runs ---------------------------------------------------------------------


@dataclass
class EvalRun:
    key: str
    agent: str
    seed: int
    thresholds: dict[str, float]
    config: dict[str, Any]
    weights: str | None

    @property
    def overrides(self) -> dict[str, float]:
        return dict(self.config.get("eval_overrides") or {})


def eval_runs(store, scenario: str, train_keys: set[str]) -> list[EvalRun]:
    """Finished evaluation runs on `scenario` of the given trained checkpoints (any override,
    any threshold, any episode count)."""
    out = []
    with store.session() as s:
        for chunk in _chunks(sorted(train_keys)):
            for r in s.scalars(
                select(Run).where(
                    Run.kind == "eval",
                    Run.status == "done",
                    Run.scenario == scenario,
                    Run.depends_on.in_(chunk),
                )
            ):
                out.append(
                    EvalRun(
                        r.key,
                        r.agent,
                        r.seed,
                        dict(r.thresholds or {}),
                        dict(r.config or {}),
                        r.depends_on,
                    )
                )
    return out


def one_per_cell(runs: list[EvalRun]) -> list[EvalRun]:
    """One run per (checkpoint, thresholds, overrides): the one with the most episodes, so
    repeated `tram eval --episodes N` calls never pool one seed twice."""
    best: dict[str, EvalRun] = {}
    for r in runs:
        cell = json.dumps([r.weights, r.thresholds, r.overrides], sort_keys=True)
        if cell not in best or r.config.get("episodes", 0) > best[cell].config.get("episodes", 0):
            best[cell] = r
    return list(best.values())


def episodes_with(store, keys: list[str], outcome: str) -> pd.DataFrame:
    """(key, seed, index) of the runs' episodes with `outcome`, ordered by key then index."""
    rows = []
    with store.session() as s:
        for chunk in _chunks(sorted(keys)):
            rows += s.execute(
                select(Episode.run_key, Episode.seed, Episode.index)
                .where(Episode.run_key.in_(chunk), Episode.outcome == outcome)
                .order_by(Episode.run_key, Episode.index)
            ).all()
    return pd.DataFrame(rows, columns=["key", "seed", "index"])


# --- replaying one episode -----------------------------------------------------------------


@dataclass
class StepFrame:
    """One decision of a replayed episode, with the scene it was taken in (environment 0)."""

    t: float  # s, episode time of the observation
    action: int
    fallback: bool
    cv_chosen: float
    cv: np.ndarray  # (A,) c_v of every learner action (masked ones included)
    mean_q: np.ndarray  # (A,)
    available: np.ndarray  # (A,) bool
    ego_p: float  # m, ego's front to lane 0's zone (positive before it)
    ego_v: float
    cars: list[tuple[int, float, float, bool]] = field(default_factory=list)  # lane, p, v, stops


@dataclass
class Replay:
    frames: list[StepFrame]
    outcome: str
    end_time: float  # s, episode time at its end (the collision's, for a collision)
    bidirectional: bool
    lane_width: float
    car_length: float


def replay_episode(
    agent,
    env_kind,
    params: dict[str, Any],
    seed: int,
    index: int,
    observation: str = "observed",
    max_steps: int = 400,
) -> Replay:
    """Episode `index` of episode seed `seed`, acted by `agent` (an RPFAgent with trace=True),
    on one environment; the scene is read from the simulator's state before every decision."""
    env = env_kind.make_vec(params, 1, seed, observation)
    sim = getattr(env, "sim", None)
    if sim is None or not hasattr(sim.state, "ego_p"):
        raise TramError(
            f"env kind {env_kind.name!r} exposes no Paper C scene to draw",
            "Paper C's figures replay Paper C episodes",
        )
    obs, info = env.reset(seed=seed, options={"episode_start": int(index)})
    agent.reset(np.ones(1, bool), obs, info)
    agent.trace = True
    agent.clear_steps()
    frames, outcome, t = [], 0, 0.0
    for _ in range(max_steps):
        st = sim.state
        mask = np.asarray(info.get("action_mask", np.ones((1, 1), bool)))[0]
        cars = [
            (int(st.lane[0, j]), float(st.p[0, j]), float(st.v[0, j]), bool(st.stop[0, j]))
            for j in np.flatnonzero(st.alive[0])
        ]
        bidir = bool(st.bidir[0])
        action = agent.act(obs, info)
        d = agent.decisions[-1]
        frames.append(
            StepFrame(
                t=t,
                action=int(action[0]),
                fallback=bool(d.fallback[0]),
                cv_chosen=float(d.cv_chosen[0]),
                cv=d.cv[0].copy(),
                mean_q=d.mean_q[0].copy(),
                available=mask.copy(),
                ego_p=float(st.ego_p[0]),
                ego_v=float(st.ego_v[0]),
                cars=cars,
            )
        )
        obs, _, term, trunc, info = env.step(action)
        t = float(np.asarray(info["episode_time"])[0])
        if term[0] or trunc[0]:
            outcome = int(np.asarray(info["outcome"])[0])
            break
    env.close()
    label = env_kind.outcomes.codes.get(outcome, "running")
    prm = getattr(env, "params", None)
    return Replay(
        frames,
        label,
        t,
        bidir,
        float(getattr(prm, "lane_width", 3.5)),
        float(getattr(prm, "car_length", 4.0)),
    )


def trace_frame(replay: Replay, action_names: tuple[str, ...]) -> pd.DataFrame:
    """One row per decision: time (also relative to the episode's end), chosen action, its
    c_v, a_safe flag and every action's c_v (NaN where the action was not available)."""
    end = replay.end_time
    recs = []
    for f in replay.frames:
        rec = {
            "t": f.t,
            "t_to_end": f.t - end,
            "action": f.action,
            "fallback": int(f.fallback),
            "cv_chosen": f.cv_chosen,
            "ego_p": f.ego_p,
            "ego_v": f.ego_v,
        }
        for a, name in enumerate(action_names[: len(f.cv)]):
            rec[f"cv_{name}"] = float(f.cv[a]) if f.available[a] else math.nan
        recs.append(rec)
    return pd.DataFrame(recs)
