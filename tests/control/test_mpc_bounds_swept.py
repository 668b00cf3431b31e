"""The swept zone test of B.6 / B.7 (MPCParams.zone_test = "swept", Paper B's env kind):
bounds that hold in continuous time, against hand-computed steps. Times t_k = k / 30 s; a car
is in the zone while |p - v t| <= 3 m; Delta = 3 m. Column k - 1 holds step k."""

from __future__ import annotations

import numpy as np

from tram.control.mpc import GIVE_WAY, TAKE_WAY, MPCParams, build_bounds

GRID, SWEPT = MPCParams(), MPCParams(zone_test="swept")
N = GRID.horizon


def _bounds(kind, ego_cross, car_p, car_v, prm):
    one = lambda x: np.array([[x]], dtype=float)  # noqa: E731
    return build_bounds(
        np.array([kind]),
        np.array([0]),
        one(ego_cross),
        one(car_p),
        one(car_v),
        np.array([[True]]),
        prm,
    )


def _steps(bound: np.ndarray) -> list[int]:
    return [k + 1 for k in np.flatnonzero(np.isfinite(bound[0]))]


def test_give_way_holds_through_the_step_in_which_the_car_leaves():
    # car 1.36 m past its crossing point at 21.17 m/s: |p| <= 3 at t_0..t_2 (p(t_2) = -2.77),
    # out at t_3 (-3.48); it leaves at t = 1.64 / 21.17 = 0.077 s, inside step 3 (t_2..t_3)
    _lo, grid = _bounds(GIVE_WAY, 4.22, -1.36, 21.17, GRID)
    _lo, swept = _bounds(GIVE_WAY, 4.22, -1.36, 21.17, SWEPT)
    assert _steps(grid) == [1, 2]  # ego may be in the zone at t_3 while the car still was
    assert _steps(swept) == [1, 2, 3]  # p_3 <= c - Delta bounds ego until t_3
    np.testing.assert_allclose(swept[0, :3], 4.22 - 3.0)


def test_give_way_for_a_car_that_only_crosses_between_grid_times_is_kept():
    # a car inside now and gone one step later: p = -2.5 at t_0 (inside), -3.5 at t_1: the grid bounds no step, swept bounds step 1
    _lo, grid = _bounds(GIVE_WAY, 10.0, -2.5, 30.0, GRID)
    _lo, swept = _bounds(GIVE_WAY, 10.0, -2.5, 30.0, SWEPT)
    assert _steps(grid) == []
    assert _steps(swept) == [1]


def test_take_way_covers_the_steps_next_to_the_cars_time_in_the_zone():
    # car 20.5 m before its crossing at 30 m/s (1 m a step): p(t_17) = 3.5 out, p(t_18) = 2.5
    # in, ..., p(t_23) = -2.5 in, p(t_24) = -3.5 out
    lo_grid, _hi = _bounds(TAKE_WAY, 5.0, 20.5, 30.0, GRID)
    lo_swept, _hi = _bounds(TAKE_WAY, 5.0, 20.5, 30.0, SWEPT)
    assert _steps(lo_grid) == list(range(18, 24))
    # swept: in the zone during [t_17, t_18] and [t_23, t_24] too, so steps 17 .. 24
    assert _steps(lo_swept) == list(range(17, 25))
    np.testing.assert_allclose(lo_swept[0, 16:24], 5.0 + 3.0)
