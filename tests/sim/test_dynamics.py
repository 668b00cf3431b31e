"""Physics, collisions, outcomes and respawns on hand-built states (both backends)."""

import numpy as np
import pytest

from tram.sim import IntersectionParams, Outcome
from tram.sim.idm import idm
from tram.sim.paper_d.dynamics import car_accelerations, collisions
from tram.sim.paper_d.params import CLR_ALL_RULES

P = IntersectionParams()


def test_swept_collision_between_substep_endpoints():
    # a 4 s substep: both vehicles jump from before the zone to beyond it, the test still sees
    # that they were inside at the same time; and a car arriving after ego left is no hit
    prm = IntersectionParams(dt_decision=4.0, dt_physics=4.0)
    e0, e1 = np.array([2.5]), np.array([-17.5])
    hit = collisions(
        e0,
        e1,
        np.array([[3.5, 14.0, 20.0]]),
        np.array([[-16.5, -6.0, 0.0]]),
        np.array([[True, False, False]]),
        prm,
    )
    assert hit[0]
    miss = collisions(
        e0,
        e1,
        np.array([[3.5, 14.0, 20.0]]),
        np.array([[-16.5, -6.0, 0.0]]),
        np.array([[False, True, True]]),
        prm,
    )
    assert not miss[0]


def test_head_on_timing_collides(step_fn, make_state):
    # ego and a car with equal distance and speed reach the zone together: take way collides
    step = step_fn
    s = make_state(P, ego_p=10.0, ego_v=5.0, cars=[dict(p=10.0, v=5.0, vdes=5.0)])
    outcomes = []
    for _ in range(3):
        s, out, rew, _ = step(s, np.array([0]), P)
        outcomes.append(int(out[0]))
        if out[0]:
            break
    assert outcomes[-1] == Outcome.COLLISION
    assert rew[0] == P.r_collision
    # collision time: both enter at t = 2 s and the test fires within the first substep after
    assert s.substep[0] * P.dt_physics == pytest.approx(2.0 + P.dt_physics)


def test_yield_action_avoids_the_same_car(step_fn, make_state):
    step = step_fn
    s = make_state(P, ego_p=10.0, ego_v=5.0, cars=[dict(p=10.0, v=5.0, vdes=5.0)])
    for _ in range(3):
        s, out, _, _ = step(s, np.array([1]), P)
        assert out[0] != Outcome.COLLISION
    assert 0.0 < s.ego_p[0] < 10.0  # stopped before the conflict zone


def test_goal(step_fn, make_state):
    step = step_fn
    s = make_state(
        P, ego_p=-(P.lane_width + P.goal_distance) + 5.0, ego_v=5.0, cars=[dict(p=40.0, v=2.0)]
    )
    s, out, rew, _ = step(s, np.array([0]), P)
    assert out[0] == Outcome.GOAL and rew[0] == P.r_goal


@pytest.mark.parametrize(
    "car_yields, expected", [(True, Outcome.DEADLOCK), (False, Outcome.SAFE_STOP)]
)
def test_stop_outcome_deadlock_or_safe_stop(step_fn, make_state, car_yields, expected):
    # ego stands at its line for almost T_stop; a yielding car stands at its own line -> deadlock,
    # a take-way car keeps driving -> safe stop
    step = step_fn
    car = dict(p=3.0, v=0.0, yld=True) if car_yields else dict(p=30.0, v=5.0, vdes=5.0)
    s = make_state(P, ego_p=3.0, ego_v=0.0, cars=[car], stop_count=P.stop_substeps - 2)
    s, out, rew, _ = step(s, np.array([1]), P)
    assert out[0] == expected
    assert s.substep[0] == 2  # terminal at the second substep, exactly T_stop of standstill
    assert rew[0] == (P.r_deadlock if car_yields else P.r_safe_stop)


def test_yielding_car_released_after_ego_cleared(step_fn, make_state):
    step = step_fn
    car = dict(p=2.5, v=0.0, yld=True, vdes=5.0)
    s = make_state(P, ego_p=-(P.lane_width + P.car_length) - 0.5, ego_v=0.5, cars=[car])
    s, _, _, _ = step(s, np.array([1]), P)  # ego has cleared the zone: the car drives on
    assert s.v[0, 0] > 0.5
    never = IntersectionParams(yield_release="never")
    s = make_state(never, ego_p=-(P.lane_width + P.car_length) - 0.5, ego_v=0.5, cars=[car])
    s, _, _, _ = step(s, np.array([1]), never)
    assert s.v[0, 0] == 0.0


def test_overtake_flag_changes_conflict_car_dynamics(make_state):
    # a conflict car right behind a slow leader: normally it brakes (D.8 with the interaction
    # term); in the overtake scenario it uses D.10 only and accelerates
    cars = [dict(p=10.0, v=1.0, vdes=2.0), dict(p=16.0, v=5.0, vdes=7.0, overtaker=True)]
    normal = IntersectionParams()
    over = IntersectionParams(overtake=True)
    a_norm = car_accelerations(make_state(normal, 40.0, 5.0, cars), np.array([False]), normal)
    a_over = car_accelerations(make_state(over, 40.0, 5.0, cars), np.array([False]), over)
    assert a_norm[0, 1] < -1.0
    assert a_over[0, 1] == pytest.approx(0.73 * (1 - (5 / 7) ** 4))
    assert a_norm[0, 0] == pytest.approx(a_over[0, 0])  # the other car is unchanged
    # and the cars behind the overtaker ignore it (it passes on the opposite lane)
    cars3 = cars + [dict(p=22.0, v=5.0, vdes=5.0)]
    o3 = IntersectionParams(overtake=True, n_cars=3)
    n3 = IntersectionParams(n_cars=3)
    a3o = car_accelerations(make_state(o3, 40.0, 5.0, cars3), np.array([False]), o3)
    a3n = car_accelerations(make_state(n3, 40.0, 5.0, cars3), np.array([False]), n3)
    # the third car follows the slow car at 10 m (gap 8 m), not the overtaker at 16 m (gap 2 m)
    expect = idm(5.0, 5.0 - 1.0, 22.0 - 10.0 - 4.0, 5.0, 0.73, 2.0, 4.0, 2.0, 1.5)
    assert a3o[0, 2] == pytest.approx(expect)
    assert a3n[0, 2] == pytest.approx(-9.0)  # braking limit behind the close overtaker


def test_respawn_after_passing(step_fn, make_state):
    step = step_fn
    prm = IntersectionParams(n_cars=2, **CLR_ALL_RULES)  # re-entry at p_lim after a delay
    s = make_state(
        prm, ego_p=60.0, ego_v=0.0, cars=[dict(p=-6.0, v=6.0, vdes=6.0), dict(p=30.0, v=2.0)]
    )
    s.pend_delay[0, 0] = 0.5
    s.pend_v[0, 0] = 3.0
    s, out, _, spawned = step(s, np.array([1]), prm)
    assert s.gen[0, 0] == 1 and s.alive[0, 0]
    assert s.p[0, 0] <= prm.p_lim and s.p[0, 0] > prm.p_lim - 2 * 3.0
    assert s.gen[0, 1] == 0
