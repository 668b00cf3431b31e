"""B.5d per action (Paper B §4.1): the bounds of build_bounds against hand-computed ones.

Times t_k = k / 30 s, k = 1..100; column k - 1 holds step k. A car "in the intersection"
while |p - v t_k| <= 3 m (zone), Delta = 3 m, follow distance 8 m (MPCParams defaults).
Positions are chosen so that no step lies on a window's edge.
"""

from __future__ import annotations

import numpy as np
import pytest

from tram.control.mpc import (
    FOLLOW,
    FREE,
    GIVE_WAY,
    STOP,
    TAKE_WAY,
    MPCParams,
    build_bounds,
    stg_action_kinds,
)

PRM = MPCParams()
N = PRM.horizon
INF = np.inf


def steps(first: int, last: int) -> np.ndarray:
    """Bool (N,) of the steps first..last (1-based, inclusive)."""
    k = np.arange(1, N + 1)
    return (k >= first) & (k <= last)


def bounds(kind, target, ego_cross, car_p, car_v, present=None, prm=PRM, stop_line=None):
    ego_cross, car_p, car_v = (
        np.atleast_2d(np.asarray(a, float)) for a in (ego_cross, car_p, car_v)
    )
    present = np.ones_like(car_p, bool) if present is None else np.atleast_2d(present)
    lo, hi = build_bounds(
        np.array([kind]), np.array([target]), ego_cross, car_p, car_v, present, prm, stop_line
    )
    return lo[0], hi[0]


def test_take_way_one_car():
    # car 30.5 m before its crossing at 10 m/s: in the zone for t in [2.75, 3.35] s, i.e.
    # steps 83 (t = 2.767) .. 100 (t = 3.333); ego's crossing point 20 m ahead
    lo, hi = bounds(TAKE_WAY, 0, [20.0], [30.5], [10.0])
    want = np.where(steps(83, 100), 23.0, -INF)
    np.testing.assert_array_equal(lo, want)
    assert np.all(hi == INF)


def test_give_way_one_car_until_it_has_left():
    # car 10.5 m before at 10 m/s: in the zone for t in [0.75, 1.35] s (steps 23..40), past
    # it (p < -3 m) from step 41 on; ego waits 3 m before its crossing point (20 m) until then
    lo, hi = bounds(GIVE_WAY, 0, [20.0], [10.5], [10.0])
    np.testing.assert_array_equal(hi, np.where(steps(1, 40), 17.0, INF))
    assert np.all(lo == -INF)


def test_give_way_ignores_cars_out_of_horizon_passed_crossings_and_absent_cars():
    # car 0 never reaches the zone in 3.33 s (200 m away); ego already 4 m past car 1's
    # crossing; car 2 is not there: nothing to give way to
    lo, hi = bounds(
        GIVE_WAY, 0, [20.0, -4.0, 20.0], [200.0, 10.5, 10.5], [10.0] * 3, [[True, True, False]]
    )
    assert np.all(hi == INF) and np.all(lo == -INF)


def test_stopped_car_in_the_zone_blocks_the_whole_horizon():
    lo, hi = bounds(GIVE_WAY, 0, [20.0], [1.0], [0.0])
    np.testing.assert_array_equal(hi, np.full(N, 17.0))


def two_cars():
    # double crossing: car 0 at crossing 20 m (steps 23..40), car 1 at crossing 32 m
    # (30.5 m at 10 m/s: steps 83..100)
    return [20.0, 32.0], [10.5, 30.5], [10.0, 10.0]


def test_take_way_two_cars_per_car_and_as_printed():
    lo, _ = bounds(TAKE_WAY, 0, *two_cars())
    np.testing.assert_array_equal(
        lo, np.select([steps(23, 40), steps(83, 100)], [23.0, 35.0], -INF)
    )
    # B.6 as printed: the farthest crossing (32 m) + Delta whenever any car is in the zone
    lo, _ = bounds(TAKE_WAY, 0, *two_cars(), prm=MPCParams(bound_rule="extreme"))
    np.testing.assert_array_equal(lo, np.where(steps(23, 40) | steps(83, 100), 35.0, -INF))


def test_give_way_two_cars_per_car_and_as_printed():
    _, hi = bounds(GIVE_WAY, 0, *two_cars())
    np.testing.assert_array_equal(hi, np.select([steps(1, 40), steps(41, 100)], [17.0, 29.0], INF))
    # B.7 as printed: the nearest crossing (20 m) - Delta until the last car has left
    _, hi = bounds(GIVE_WAY, 0, *two_cars(), prm=MPCParams(bound_rule="extreme"))
    np.testing.assert_array_equal(hi, np.full(N, 17.0))


def test_follow_a_car_and_the_three_cases_of_the_others():
    # follow car 0 (crossing 20 m, 10.5 m before it at 10 m/s); car 1 at the same crossing
    # behind it (30.5 m: ego goes before it -> take way); car 2 at a later crossing (32 m,
    # steps 23..40 in its zone -> give way); car 3 at an earlier crossing (12 m, 30.5 m at
    # 10 m/s -> take way)
    ego_cross = [20.0, 20.0, 32.0, 12.0]
    car_p = [10.5, 30.5, 10.5, 30.5]
    car_v = [10.0] * 4
    lo, hi = bounds(FOLLOW, 0, ego_cross, car_p, car_v)
    t = PRM.times
    own = np.maximum(20.0 - 3.0, 20.0 - (10.5 - 10.0 * t) - 8.0)
    want_hi = np.minimum(own, np.where(steps(1, 40), 29.0, INF))
    want_lo = np.select([steps(83, 100)], [23.0], -INF)  # car 1: 20 + 3; car 3: 12 + 3 < 23
    want_lo = np.maximum(want_lo, np.where(steps(83, 100), 15.0, -INF))
    np.testing.assert_allclose(hi, want_hi, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(lo, want_lo)
    # the followed car's own bound: wait before its crossing, then 8 m behind it
    assert hi[0] == 17.0 and hi[-1] == pytest.approx(20.0 - (10.5 - 10.0 * t[-1]) - 8.0)


def test_follow_the_car_behind_at_the_same_crossing_gives_way_to_the_one_ahead():
    # follow car 1 (30.5 m), car 0 (10.5 m) is ahead of it at the same crossing: give way
    lo, hi = bounds(FOLLOW, 1, [20.0, 20.0], [10.5, 30.5], [10.0, 10.0])
    t = PRM.times
    own = np.maximum(17.0, 20.0 - (30.5 - 10.0 * t) - 8.0)
    np.testing.assert_allclose(hi, np.minimum(own, np.where(steps(1, 40), 17.0, INF)), atol=1e-12)
    assert np.all(lo == -INF)


def test_follow_an_absent_car_builds_keep_speed():
    present = [[True, False]]
    lo_f, hi_f = bounds(FOLLOW, 1, *two_cars(), present=present)
    lo_t, hi_t = bounds(TAKE_WAY, 0, *two_cars(), present=present)
    np.testing.assert_array_equal(lo_f, lo_t)
    np.testing.assert_array_equal(hi_f, hi_t)
    assert np.isfinite(lo_f).any()


def test_stop_and_free():
    lo, hi = bounds(STOP, 0, *two_cars(), stop_line=np.array([16.25]))
    assert np.all(hi == 16.25) and np.all(lo == -INF)
    lo, hi = bounds(FREE, 0, *two_cars())
    assert np.all(hi == INF) and np.all(lo == -INF)


def test_stg_actions_map_to_kinds():
    kind, target = stg_action_kinds(np.array([0, 1, 2, 5]), PRM)
    assert kind.tolist() == [TAKE_WAY, GIVE_WAY, FOLLOW, FOLLOW]
    assert target[2:].tolist() == [0, 3]
    alt = MPCParams(keep_speed_kind="keep_speed", stop_kind="stop")
    assert stg_action_kinds(np.array([0, 1]), alt)[0].tolist() == [FREE, STOP]


def test_batch_rows_are_independent():
    # the same two scenes, batched, give the rows they give alone
    ego_cross, car_p, car_v = (np.array([a, a]) for a in two_cars())
    kind, target = np.array([TAKE_WAY, GIVE_WAY]), np.zeros(2, int)
    lo, hi = build_bounds(kind, target, ego_cross, car_p, car_v, np.ones((2, 2), bool), PRM)
    for e in range(2):
        lo1, hi1 = bounds(kind[e], 0, *two_cars())
        np.testing.assert_array_equal(lo[e], lo1)
        np.testing.assert_array_equal(hi[e], hi1)
