"""Rules of several environments stepped together, and rule boundaries, by hand (default backend
and numpy path): each environment's outcome and respawn depend on its own cars only."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import IntersectionParams, IntersectionSim, Outcome
from tram.sim.paper_d.params import CLR_ALL_RULES

# one physics substep per step; numbers worked out for the clr-all geometry and respawn
ONE = {"dt_decision": 0.25, "dt_physics": 0.25, **CLR_ALL_RULES}
HOLD = {"yield_release": "stand_time", "yield_release_time": 30.0}  # yielders keep waiting


def _batch(prm: IntersectionParams, envs: list[dict], backend: str) -> IntersectionSim:
    """A simulator whose environment e holds envs[e] = {ego_p, ego_v, cars, stop_count}."""
    E = len(envs)
    sim = IntersectionSim(prm, E, seed=4, backend=backend)
    sim.reset_slots(np.arange(E), np.arange(E))
    s = sim.state
    for e, env in enumerate(envs):
        s.ego_p[e], s.ego_v[e] = env["ego_p"], env["ego_v"]
        s.stop_count[e], s.substep[e] = env.get("stop_count", 0), 0
        for j in range(prm.n_cars):
            c = env["cars"][j] if j < len(env["cars"]) else None
            s.alive[e, j] = c is not None
            s.stand[e, j], s.released[e, j] = 0, False
            if c is None:
                s.timer[e, j] = env.get("timer", 1e9)  # empty slot (never respawns by default)
                s.pend_v[e, j], s.pend_p[e, j] = env.get("pend_v", 2.0), env.get("pend_p", 0.0)
                continue
            s.p[e, j], s.v[e, j], s.yld[e, j] = c["p"], c["v"], c.get("yld", False)
            s.vdes[e, j], s.ab[e, j], s.overtaker[e, j] = c.get("vdes", 5.0), 2.0, False
    return sim


def _yielder(p: float) -> dict:
    return {"p": p, "v": 0.0, "yld": True}  # stands still: v' = max(0 + a dt, 0) = 0, p' = p


def test_all_standing_deadlock_is_decided_per_environment(backend):
    # ego completes T_stop in both. env 0: an empty lane, nobody waits for ego -> safe stop;
    # env 1: a yielder waits alone at its line -> deadlock
    prm = IntersectionParams(n_cars=2, deadlock_rule="all_standing", **ONE, **HOLD)
    stop = prm.stop_substeps - 1  # this substep completes T_stop
    sim = _batch(
        prm,
        [
            {"ego_p": 3.0, "ego_v": 0.0, "cars": [], "stop_count": stop},
            {"ego_p": 3.0, "ego_v": 0.0, "cars": [_yielder(2.0)], "stop_count": stop},
        ],
        backend,
    )
    out, _ = sim.step(np.array([1, 1]))
    assert out.tolist() == [Outcome.SAFE_STOP, Outcome.DEADLOCK]


@pytest.mark.parametrize("p, expected", [(5.0, Outcome.DEADLOCK), (5.5, Outcome.SAFE_STOP)])
def test_near_yielder_counts_a_yielder_exactly_at_the_distance(p, expected, backend):
    prm = IntersectionParams(
        n_cars=1, deadlock_rule="near_yielder", deadlock_distance=5.0, **ONE, **HOLD
    )
    sim = _batch(
        prm,
        [{"ego_p": 3.0, "ego_v": 0.0, "cars": [_yielder(p)], "stop_count": prm.stop_substeps - 1}],
        backend,
    )
    out, _ = sim.step(np.array([1]))
    assert out[0] == expected


def test_first_in_queue_respawn_uses_each_environments_own_room(backend):
    # both envs have slot 1 ready (v0 = 2: needs 50 - (p_last + 4) >= 5, p_last <= 41);
    # env 0's last car stands at 20 m (room), env 1's at 44 m (none)
    prm = IntersectionParams(**{**ONE, **HOLD, "n_cars": 2, "respawn_queue": "first"})
    envs = [
        {"ego_p": 60.0, "ego_v": 0.0, "cars": [_yielder(p)], "timer": 0.0} for p in (20.0, 44.0)
    ]
    sim = _batch(prm, envs, backend)
    sim.step(np.array([1, 1]))
    assert sim.state.alive[:, 1].tolist() == [True, False]
    assert sim.state.p[0, 1] == 50.0


@pytest.mark.parametrize("behind, spawns", [(36.5, True), (32.5, False)])
def test_uniform_respawn_keeps_a_safe_gap_to_a_moving_car_behind(behind, spawns, backend):
    # entry at x = 25 m; a take-way car behind drives at v = v_des = 2 m/s, about 0.5 m per
    # substep: it must keep p_b - (x + L) >= d0 + v_b * T_gap = 2 + 3 = 5. From 36.5 it is at
    # ~36.0 (gap ~7: room); from 32.5 at ~32.0 (gap ~3: none; without the v_b term 3 >= 2).
    prm = IntersectionParams(**{**ONE, **HOLD, "n_cars": 3, "respawn_position": "uniform"})
    env = {
        "ego_p": 60.0,
        "ego_v": 0.0,
        "timer": 0.0,
        "pend_v": 1.0,
        "pend_p": 25.0,
        "cars": [_yielder(10.0), {"p": behind, "v": 2.0, "vdes": 2.0}],
    }
    sim = _batch(prm, [env], backend)
    sim.step(np.array([1]))
    s = sim.state
    assert s.p[0, 1] == pytest.approx(behind - 0.5, abs=0.05)
    assert bool(s.alive[0, 2]) is spawns
    if spawns:
        assert (s.p[0, 2], s.v[0, 2]) == (25.0, 1.0)
