"""Paper C physics on hand-built states: jerk and acceleration limits, the fallback action,
IDM targets of the actions, collision geometry of both crossings, moving cars back, stopping."""

import numpy as np
import pytest

from tram.sim.paper_c import PaperCParams
from tram.sim.paper_c.dynamics import decision_step, follow_target
from tram.sim.paper_c.outcomes import PaperCOutcome
from tram.sim.paper_c.spawn import ABSENT_P
from tram.sim.paper_c.state import PaperCState

P = PaperCParams()
FALLBACK = P.fallback_action
STEP = {"fn": decision_step}


@pytest.fixture(autouse=True)
def step_backend(backend):
    """Every test runs on the numpy decision step and on the numba kernel (if installed)."""
    if backend == "numba":
        from tram.sim.paper_c.kernel_numba import decision_step_numba

        STEP["fn"] = decision_step_numba
    else:
        STEP["fn"] = decision_step
    yield backend
    STEP["fn"] = decision_step


def make_state(ego_p, ego_v, cars=(), ego_a=0.0, bidir=False, prm=P):
    """One environment; cars = dicts with p, v and optional lane, vdes, stop, pend_stop."""
    s = PaperCState.empty(1, prm.n_obs_cars)
    s.ego_p[0], s.ego_v[0], s.ego_a[0], s.bidir[0] = ego_p, ego_v, ego_a, bidir
    s.p[:] = ABSENT_P
    for j, c in enumerate(cars):
        s.alive[0, j] = True
        s.p[0, j], s.v[0, j] = c["p"], c["v"]
        s.lane[0, j] = c.get("lane", 0)
        s.vdes[0, j] = c.get("vdes", max(c["v"], 8.0))
        s.stop[0, j] = c.get("stop", False)
        s.pend_stop[0, j] = c.get("pend_stop", False)
    return s


def run(s, action, n, prm=P, car=0):
    """n decision steps with a fixed action; returns (state, outcomes, rewards)."""
    outs, rews = [], []
    for _ in range(n):
        s, out, r, _ = STEP["fn"](s, np.array([action]), np.array([car]), prm)
        outs.append(int(out[0]))
        rews.append(float(r[0]))
        if out[0]:
            break
    return s, outs, rews


def test_jerk_limit_and_jerk_penalty():
    # from standstill far away, take way wants a = idm_a = 2 m/s^2: the jerk limit ramps it
    s, _, rews = run(make_state(60.0, 0.0), 0, 1)
    assert s.ego_a[0] == pytest.approx(6 * P.j_max * P.dt_physics)  # 6 physics steps of 0.2
    # every physics step at |j| = j_max costs dt / tau_max: 6 * 0.04 / 20
    assert rews[0] == pytest.approx(-6 * P.dt_physics / P.time_limit)


def test_acceleration_limit_of_learner_actions():
    # give way 6 m before the zone at 12 m/s: the IDM wants far more than a_max of braking
    s, _, _ = run(make_state(6.0, 12.0, ego_a=-P.a_max), 1, 3)
    assert s.ego_a[0] == pytest.approx(-P.a_max)
    loose = PaperCParams(a_max=50.0)
    s, _, _ = run(make_state(6.0, 12.0, ego_a=-P.a_max, prm=loose), 1, 3, prm=loose)
    assert s.ego_a[0] < -P.a_max - 1.0


def test_fallback_has_no_jerk_limit_and_a_max_10():
    s0 = make_state(6.0, 12.0)
    safe, _, r_safe = run(s0.copy(), FALLBACK, 1)
    gw, _, r_gw = run(s0.copy(), 1, 1)
    assert safe.ego_a[0] == pytest.approx(-P.a_max_fallback)  # reached in one physics step
    assert gw.ego_a[0] == pytest.approx(-6 * P.j_max * P.dt_physics)  # jerk-limited
    assert safe.ego_v[0] < gw.ego_v[0] - 1.0
    assert safe.fallback_steps[0] == 1 and gw.fallback_steps[0] == 0
    assert r_gw[0] == pytest.approx(-6 * P.dt_physics / P.time_limit)
    assert r_safe[0] < 10 * r_gw[0]  # the jerk of a_safe is not bounded by j_max


def test_follow_target_distance_and_time_gap():
    # car ahead of ego (nearer its crossing point): target distance p_e^c - p_o^c, speed v_o
    s = make_state(30.0, 10.0, cars=[{"p": 12.0, "v": 9.0}])
    d, v = follow_target(s, np.array([0]), P)
    assert d[0] == pytest.approx(18.0) and v[0] == 9.0
    # car farther from its crossing point than ego: time gap 0.5 s at ego's speed
    s = make_state(30.0, 10.0, cars=[{"p": 40.0, "v": 9.0}])
    d, _ = follow_target(s, np.array([0]), P)
    assert d[0] == pytest.approx(P.follow_time_gap * 10.0)
    # a car on the bottom lane is measured to its own zone, lane_width further along ego's path
    s = make_state(30.0, 10.0, cars=[{"p": 12.0, "v": 9.0, "lane": 1}], bidir=True)
    d, _ = follow_target(s, np.array([0]), P)
    assert d[0] == pytest.approx(18.0 + P.lane_width)


def test_following_a_car_behind_brakes_and_following_an_absent_car_is_take_way():
    cars = [{"p": 45.0, "v": 10.0}]
    behind, _, _ = run(make_state(30.0, 10.0, cars=cars), 2, 2)
    take, _, _ = run(make_state(30.0, 10.0, cars=cars), 0, 2)
    absent, _, _ = run(make_state(30.0, 10.0, cars=cars), 3, 2, car=1)
    assert behind.ego_a[0] < -1.0 < 0 < take.ego_a[0]
    assert absent.ego_p[0] == take.ego_p[0] and absent.ego_a[0] == take.ego_a[0]


def test_give_way_stops_before_the_intersection():
    s, outs, _ = run(make_state(40.0, 10.0), 1, 60)
    assert set(outs) == {0}
    assert s.ego_v[0] < 0.05
    assert 0.0 < s.ego_p[0] < P.d0 + 1.0


@pytest.mark.parametrize("lane, expected", [(0, PaperCOutcome.GOAL), (1, PaperCOutcome.COLLISION)])
def test_collision_geometry_depends_on_the_cars_lane(lane, expected):
    # ego occupies zone 0 for t in ~[0.1, 0.85] s and zone 1 for ~[0.45, 1.2] s; the car
    # occupies its zone for [0.95, 1.7] s: a hit only if its zone is the second one
    s = make_state(1.0, 10.0, cars=[{"p": 9.5, "v": 10.0, "vdes": 10.0, "lane": lane}], bidir=True)
    _, outs, rews = run(s, 0, 20)
    assert outs[-1] == expected
    assert rews[-1] == pytest.approx(P.r_goal if lane == 0 else P.r_collision, abs=0.05)


def test_goal_is_past_the_last_crossing_point():
    single, outs_s, _ = run(make_state(5.0, 10.0), 0, 20)
    bidir, outs_b, _ = run(make_state(5.0, 10.0, bidir=True), 0, 20)
    assert outs_s[-1] == outs_b[-1] == PaperCOutcome.GOAL
    last_cross = -0.5 * P.lane_width
    assert single.ego_p[0] <= last_cross - P.goal_distance < single.ego_p[0] + 0.6
    assert bidir.ego_p[0] <= last_cross - P.lane_width - P.goal_distance < bidir.ego_p[0] + 0.6
    assert len(outs_b) > len(outs_s) - 1


def test_car_at_the_end_of_its_road_moves_back_keeping_its_speed():
    end = -(P.road_exit + 0.5 * P.lane_width)
    entry = P.entry_distance - 0.5 * P.lane_width
    s = make_state(60.0, 0.0, cars=[{"p": end + 0.1, "v": 10.0, "vdes": 10.0}])
    s, _, _ = run(s, 1, 1)
    assert s.alive[0, 0] and s.gen[0, 0] == 1 and not s.stop[0, 0]
    assert entry - 0.25 * 10.0 < s.p[0, 0] < entry
    assert s.v[0, 0] == pytest.approx(10.0)
    # it takes the pre-drawn intention of its next generation
    s = make_state(60.0, 0.0, cars=[{"p": end + 0.1, "v": 10.0, "vdes": 10.0, "pend_stop": True}])
    s, _, _ = run(s, 1, 1)
    assert s.gen[0, 0] == 1 and s.stop[0, 0]
    # a car already near the entry: the moved car goes in behind it (bumper gap d0)
    s = make_state(
        60.0,
        0.0,
        cars=[
            {"p": end + 0.1, "v": 10.0, "vdes": 10.0},
            {"p": entry + 1.0, "v": 10.0, "vdes": 10.0},
        ],
    )
    s, _, _ = run(s, 1, 1)
    assert s.p[0, 0] - s.p[0, 1] == pytest.approx(P.car_length + P.d0, abs=0.3)


def test_stopping_car_stops_at_the_intersection_and_others_drive_through():
    cars = [
        {"p": 40.0, "v": 10.0, "vdes": 10.0, "stop": True},
        {"p": 40.0, "v": 10.0, "vdes": 10.0, "lane": 1},
    ]
    s, _, _ = run(make_state(60.0, 0.0, cars=cars, bidir=True), 1, 60)  # 15 s
    assert s.v[0, 0] < 0.05 and 0.0 < s.p[0, 0] < P.d0 + 0.5 and s.gen[0, 0] == 0
    assert s.gen[0, 1] >= 1  # the other car went through and was moved back
    # a stopping car whose front is already past the start of the zone cannot stop: it drives on
    s, _, _ = run(make_state(60.0, 0.0, cars=[{"p": -0.5, "v": 10.0, "stop": True}]), 1, 4)
    assert s.p[0, 0] < -8.0 and s.v[0, 0] > 9.0


def test_cars_queue_behind_a_stopped_car_in_their_lane_only():
    cars = [
        {"p": 2.0, "v": 0.0, "stop": True},
        {"p": 30.0, "v": 10.0, "vdes": 10.0},
        {"p": 30.0, "v": 10.0, "vdes": 10.0, "lane": 1},
    ]
    s, _, _ = run(make_state(60.0, 0.0, cars=cars, bidir=True), 1, 40)
    assert s.v[0, 1] < 0.1 and s.p[0, 1] > s.p[0, 0] + P.car_length  # queued, no overlap
    assert s.gen[0, 2] >= 1


def test_decision_lengths_follow_the_substep_pattern():
    s = make_state(60.0, 5.0)
    counts = []
    for _ in range(8):
        before = int(s.substep[0])
        s, _, _, _ = STEP["fn"](s, np.array([1]), np.array([0]), P)
        counts.append(int(s.substep[0]) - before)
    assert counts == [6, 6, 6, 7, 6, 6, 6, 7]  # 25 physics steps (1 s) per 4 decisions
    prm = PaperCParams(substep_pattern=[6])
    s, _, _, _ = STEP["fn"](make_state(60.0, 5.0, prm=prm), np.array([1]), np.array([0]), prm)
    assert s.substep[0] == 6 and prm.substep_pattern == (6,)
