"""Bounds on what a policy can reach under a rule set of the intersection, without training.

A calibration round that trains DQNs costs CPU-hours; these two policies cost seconds, and
they bracket the learned agents (issue 9, docs/results/paperD-calibration.md, round 5):

- `foresight` knows the true state, every car's intention and the simulator's future (the
  respawn draws included). At each decision it takes way if driving on at a = a_free from
  here reaches the goal without a collision, else it yields. It never collides where the rules
  are deterministic, and it stops only where no gap comes: an upper bound for the Oracle DQN
  (Table 3's Oracle row is 84.5 % goal, 14.45 % safe stop).
- `pessimist` knows the true positions and speeds but no intention: it takes way only if
  driving on is safe even were every car a take-way car (a yielder could only stop). It never
  collides either; the outcomes it gives up against foresight are what intentions are worth,
  a floor for a cautious DQN without intention (§5.1, Fig. 5).

Both look ahead with the numpy simulator on a copy of the state (the lookahead of one decision
is up to `horizon` decision steps of the whole batch: vectorised over environments).
"""

from __future__ import annotations

import numpy as np

from . import spawn
from .core import IntersectionSim
from .dynamics import decision_step
from .outcomes import Outcome
from .params import IntersectionParams
from .state import SimState

FORESIGHT = "foresight"
PESSIMIST = "pessimist"
POLICIES = (FORESIGHT, PESSIMIST)
TAKE_WAY, YIELD = 0, 1


def drives_on_to_goal(
    s: SimState, prm: IntersectionParams, *, assume_take_way: bool, horizon: int
) -> np.ndarray:
    """(E,) bool: taking way at every decision from state `s` ends in the goal (not a
    collision, a stop or the time limit) within `horizon` decision steps. `s` is not changed.
    assume_take_way: every car is simulated as a take-way car (intentions unknown)."""
    s = s.copy()
    if assume_take_way:
        s.yld[:] = False
    E = s.ego_p.shape[0]
    end = np.zeros(E, dtype=np.int8)
    act = np.full(E, TAKE_WAY, dtype=np.int64)
    for _ in range(horizon):
        s, out, _, spawned = decision_step(s, act, prm)
        if spawned.any():
            env, slot = np.nonzero(spawned)
            spawn.draw_pending(s, env, slot, prm)
        end = np.where(end == 0, out, end)
        if (end != 0).all():
            break
    return end == Outcome.GOAL


def bound_actions(s: SimState, prm: IntersectionParams, policy: str, horizon: int) -> np.ndarray:
    """(E,) actions of `policy` (FORESIGHT or PESSIMIST) in state `s`."""
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
    go = drives_on_to_goal(s, prm, assume_take_way=policy == PESSIMIST, horizon=horizon)
    return np.where(go, TAKE_WAY, YIELD).astype(np.int64)


def play(
    params: IntersectionParams,
    policy: str,
    episodes: int,
    seed: int = 0,
    horizon: int | None = None,
) -> np.ndarray:
    """Outcome (Outcome codes, int8) of episodes 0..episodes-1 of run seed `seed` under
    `policy`: the same episodes (cars, ego start) any agent meets at that seed."""
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    limit = int(np.ceil(params.time_limit / params.dt_decision))
    horizon = limit if horizon is None else horizon
    sim = IntersectionSim(params, episodes, seed=seed, observation="oracle", backend="numpy")
    sim.reset_slots(np.arange(episodes), np.arange(episodes))
    final = np.zeros(episodes, dtype=np.int8)
    for _ in range(limit + 1):
        live = np.flatnonzero(final == 0)
        if live.size == 0:
            break
        act = np.full(episodes, YIELD, dtype=np.int64)
        act[live] = bound_actions(sim.state.take(live), params, policy, horizon)
        out, _ = sim.step(act)
        final[live] = out[live]  # a finished episode keeps its first outcome
    return final


def outcome_shares(outcomes: np.ndarray) -> dict[str, float]:
    """Share in % of each outcome label among played episodes."""
    n = max(len(outcomes), 1)
    return {
        o.label: 100.0 * float(np.count_nonzero(outcomes == o)) / n
        for o in Outcome
        if o != Outcome.NONE
    }
