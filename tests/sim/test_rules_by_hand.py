"""Simulator rules against hand-computed values, on the default backend (numba where installed)
and the numpy path (the `backend` fixture of conftest.py).

The equivalence tests compare the numba kernel with the numpy path; a rule broken the same way
in both passes them. Each test here pins one rule to numbers worked out by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import IntersectionParams, IntersectionSim, Outcome
from tram.sim.paper_d.params import CLR_ALL_RULES

# One physics substep per decision, so one `step` is one substep of dt = 0.25 s; the numbers
# below were worked out for the clr-all geometry and respawn (3.5 m zone, re-entry at p_lim).
ONE = IntersectionParams(n_cars=2, dt_decision=0.25, dt_physics=0.25, **CLR_ALL_RULES)


def _sim(
    prm: IntersectionParams, ego_p: float, ego_v: float, cars: list[dict], backend: str = "auto"
) -> IntersectionSim:
    """A simulator of one environment holding a hand-built state."""
    sim = IntersectionSim(prm, 1, seed=3, backend=backend)
    sim.reset_slots(np.array([0]), np.array([0]))  # episode key and pending draws
    s = sim.state
    s.ego_p[0], s.ego_v[0], s.stop_count[0], s.substep[0] = ego_p, ego_v, 0, 0
    for j in range(prm.n_cars):
        c = cars[j] if j < len(cars) else None
        s.alive[0, j] = c is not None
        if c is None:
            s.timer[0, j] = 1e9  # empty slot that never respawns
            continue
        s.p[0, j], s.v[0, j], s.yld[0, j] = c["p"], c["v"], c.get("yld", False)
        s.vdes[0, j], s.ab[0, j], s.overtaker[0, j] = c.get("vdes", 5.0), c.get("ab", 2.0), False
    return sim


def _standing_yielder(p: float) -> dict:
    # v = 0 and the stop-line term is negative, so v' = max(0 + a dt, 0) = 0 and p' = p exactly
    return {"p": p, "v": 0.0, "yld": True}


# 41.0 is the boundary itself (50 - 45 = 5 = 2 + 3 exactly in floating point): room is ">="
@pytest.mark.parametrize("last, spawns", [(41.5, False), (41.0, True), (40.5, True)])
def test_respawn_needs_car_length_plus_safe_gap_behind_the_last_car(last, spawns, backend):
    # Sec. 4.1: a slot respawns at p_lim only if the bumper gap to the last car,
    # p_lim - (p_last + L), is at least d0 + v0 * T_gap. With v0 = 2 m/s:
    # 50 - (p_last + 4) >= 2 + 2 * 1.5  <=>  p_last <= 41. Forgetting L moves the limit to 45,
    # forgetting d0 to 43, forgetting v0 * T_gap to 44: all spawn at 41.5.
    sim = _sim(ONE, ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(last)], backend=backend)
    s = sim.state
    s.alive[0, 1], s.timer[0, 1] = False, 0.1  # counts down to -0.15 <= 0 in this substep: ready
    s.pend_v[0, 1], s.pend_vdes[0, 1], s.pend_ab[0, 1], s.pend_yld[0, 1] = 2.0, 6.0, 1.5, True
    sim.step(np.array([1]))
    s = sim.state
    assert s.p[0, 0] == last  # the last car did not move
    assert bool(s.alive[0, 1]) is spawns
    assert s.gen[0, 1] == int(spawns)
    if spawns:
        new_car = (s.p[0, 1], s.v[0, 1], s.vdes[0, 1], s.ab[0, 1], bool(s.yld[0, 1]))
        assert new_car == (50.0, 2.0, 6.0, 1.5, True)
    else:
        assert s.timer[0, 1] == pytest.approx(0.1 - 0.25)  # still waiting, timer kept counting


def test_respawn_room_uses_the_new_cars_own_speed(backend):
    # v0 = 4 m/s: 50 - (p_last + 4) >= 2 + 4 * 1.5 <=> p_last <= 38;
    # at 39 there is no room (v0 = 2 would fit)
    sim = _sim(ONE, ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(39.0)], backend=backend)
    s = sim.state
    s.alive[0, 1], s.timer[0, 1], s.pend_v[0, 1] = False, 0.0, 4.0
    sim.step(np.array([1]))
    assert not sim.state.alive[0, 1]
    sim = _sim(ONE, ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(37.5)], backend=backend)
    s = sim.state
    s.alive[0, 1], s.timer[0, 1], s.pend_v[0, 1] = False, 0.0, 4.0
    sim.step(np.array([1]))
    assert sim.state.alive[0, 1] and sim.state.p[0, 1] == 50.0 and sim.state.v[0, 1] == 4.0


def test_respawn_waits_for_the_delay(backend):
    # timer 0.3 s: after one 0.25 s substep 0.05 s remain (not ready), after two it is ready
    sim = _sim(ONE, ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(20.0)], backend=backend)
    s = sim.state
    s.alive[0, 1], s.timer[0, 1], s.pend_v[0, 1] = False, 0.3, 2.0
    sim.step(np.array([1]))
    assert not sim.state.alive[0, 1] and sim.state.timer[0, 1] == pytest.approx(0.05)
    sim.step(np.array([1]))
    assert sim.state.alive[0, 1] and sim.state.gen[0, 1] == 1


def test_car_that_leaves_the_zone_is_removed_and_takes_its_delay(backend):
    # p = -7.4, v = 2, free road at v = v_des (a = 0): p' = -7.4 - 2 * 0.25 = -7.9 <= -(3.5 + 4)
    leaving = {"p": -7.4, "v": 2.0, "vdes": 2.0}
    sim = _sim(ONE, ego_p=60.0, ego_v=0.0, cars=[leaving, _standing_yielder(30.0)], backend=backend)
    sim.state.pend_delay[0, 0] = 1.75
    sim.step(np.array([1]))
    s = sim.state
    assert not s.alive[0, 0] and s.timer[0, 0] == 1.75 and s.gen[0, 0] == 0
    assert s.p[0, 0] == pytest.approx(-7.9)
    # one substep earlier (p' = -7.4 + 0.4 = -7.0 > -7.5) the car is still in the lane
    inside = {"p": -7.0 + 0.5, "v": 2.0, "vdes": 2.0}
    sim = _sim(ONE, ego_p=60.0, ego_v=0.0, cars=[inside, _standing_yielder(30.0)], backend=backend)
    sim.step(np.array([1]))
    assert sim.state.alive[0, 0]


def test_one_substep_of_free_road_and_stop_line_by_hand(backend):
    # Ego takes way at v = 3, v_des = 5: a = 0.73 (1 - 0.6^4) = 0.635392, v' = 3.158848,
    # p' = 30 - (3 + 3.158848) / 2 * 0.25 = 29.230144. Car yields at p = 20, v = 4, alpha_b = 2:
    # d* = 2 + 4 * 1.5 + 4 * 4 / (2 sqrt(1.46)), a = -0.73 (d* / 20)^2, v' = 4 + a / 4.
    car = {"p": 20.0, "v": 4.0, "yld": True, "ab": 2.0}
    sim = _sim(ONE, ego_p=30.0, ego_v=3.0, cars=[car], backend=backend)
    out, rew = sim.step(np.array([0]))
    s = sim.state
    a_ego = 0.73 * (1.0 - 0.6**4)
    assert s.ego_v[0] == pytest.approx(3.0 + 0.25 * a_ego, rel=1e-12)
    assert s.ego_p[0] == pytest.approx(30.0 - 0.125 * (6.0 + 0.25 * a_ego), rel=1e-12)
    d_star = 2.0 + 6.0 + 16.0 / (2.0 * np.sqrt(0.73 * 2.0))
    a_car = -0.73 * (d_star / 20.0) ** 2
    assert s.v[0, 0] == pytest.approx(4.0 + 0.25 * a_car, rel=1e-12)
    assert s.p[0, 0] == pytest.approx(20.0 - 0.125 * (8.0 + 0.25 * a_car), rel=1e-12)
    assert out[0] == Outcome.NONE and rew[0] == ONE.r_step
    assert s.substep[0] == 1 and s.steps[0] == 1 and s.ep_return[0] == ONE.r_step
