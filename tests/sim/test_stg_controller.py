"""Paper A's short-term-goal controller (tram/control/sliding_mode.py) against eqs. A.1-A.4
computed by hand, its behaviour in closed loop, and its refused gains.

Gains of every hand computation below (the defaults): K = 0.5 1/s, c1 = -0.4 1/s, c2 = 1,
mu = 5 m/s^2, phi = 1 m/s (phi = 0 where the sign of A.2 itself is meant), a_max = 5 m/s^2.
Positions are distances to go (they shrink as a vehicle drives).
"""

import numpy as np
import pytest

from tram.control import (
    NO_REQUEST,
    SlidingModeParams,
    arbitrate,
    keep_distance,
    keep_speed,
    limit,
    sliding_mode,
    stop_at,
    surface,
    switch,
)

G = SlidingModeParams()
SIGN = SlidingModeParams(phi=0.0)


def test_defaults_are_the_documented_gains():
    assert (G.K, G.c1, G.c2, G.mu, G.phi, G.a_max) == (0.5, -0.4, 1.0, 5.0, 1.0, 5.0)
    assert G.time_constant == pytest.approx(2.5)  # -c2 / c1


def test_keep_set_speed_is_eq_a1():
    # a_p = K (v_max - v): 0.5 (30 - 20) = 5; 0.5 (30 - 32) = -1
    np.testing.assert_allclose(keep_speed(np.array([20.0, 32.0]), 30.0, 0.5), [5.0, -1.0])


def test_surface_is_eq_a3():
    # sigma = c1 x1 + c2 x2 = -0.4 (-10) + 1 (-2) = 4 - 2 = 2
    assert surface(-10.0, -2.0, -0.4, 1.0) == pytest.approx(2.0)
    # c1 = -0.8, c2 = 2: 8 - 4 = 4
    assert surface(-10.0, -2.0, -0.8, 2.0) == pytest.approx(4.0)


def test_sliding_mode_is_eq_a2_with_the_sign():
    x1 = np.array([-10.0, -10.0, -5.0])
    x2 = np.array([-2.0, -6.0, -2.0])
    # sigma = 2 > 0:   (mu - c1 x2) / c2 = 5 - (-0.4)(-2) = 5 - 0.8 = 4.2
    # sigma = -2 < 0: (-mu - c1 x2) / c2 = -5 - 2.4 = -7.4
    # sigma = 0:      sign 0, -c1 x2 / c2 = -0.8
    np.testing.assert_allclose(sliding_mode(x1, x2, -0.4, 1.0, 5.0), [4.2, -7.4, -0.8])
    # c1 = -0.8, c2 = 2 (same surface, scaled): sigma = 4 > 0, (5 - 1.6) / 2 = 1.7
    assert sliding_mode(-10.0, -2.0, -0.8, 2.0, 5.0) == pytest.approx(1.7)


def test_the_boundary_layer_replaces_the_sign_inside_phi_only():
    # x1 = -10, x2 = -3.5: sigma = 4 - 3.5 = 0.5, sat(0.5 / 1) = 0.5: 2.5 - 1.4 = 1.1
    assert sliding_mode(-10.0, -3.5, -0.4, 1.0, 5.0, phi=1.0) == pytest.approx(1.1)
    # outside the layer (|sigma| = 2 > phi) it is the sign again: 4.2
    assert sliding_mode(-10.0, -2.0, -0.4, 1.0, 5.0, phi=1.0) == pytest.approx(4.2)
    np.testing.assert_array_equal(switch(np.array([-3.0, -0.5, 0.0, 2.0]), 0.0), [-1, -1, 0, 1])
    np.testing.assert_allclose(switch(np.array([-3.0, -0.5, 0.0, 2.0]), 1.0), [-1, -0.5, 0, 1])


def test_min_arbitration_is_eq_a4_and_limit_holds_5():
    assert arbitrate(np.array(4.2), np.array(9.0)) == pytest.approx(4.2)
    assert arbitrate(np.array(2.0), np.array(NO_REQUEST), np.array(3.0)) == pytest.approx(2.0)
    np.testing.assert_allclose(limit(np.array([-7.0, 4.2, 9.0]), 5.0), [-5.0, 4.2, 5.0])


@pytest.mark.parametrize(
    ("p", "v", "p_t", "v_t", "v_set", "expected"),
    [
        # x1 = 12 + 8 - 30 = -10, x2 = 10 - 12 = -2: sigma = 2 -> a_sm = 4.2 < a_p = 9
        (30.0, 12.0, 12.0, 10.0, 30.0, 4.2),
        # x1 = 28 - 60 = -32, x2 = 2: sigma = 14.8 -> a_sm = 5 + 0.8 = 5.8 > a_p = 0.5 * 4 = 2
        (60.0, 10.0, 20.0, 12.0, 14.0, 2.0),
        # x1 = -2, x2 = -5: sigma = 0.8 - 5 = -4.2 -> a_sm = -5 - 2 = -7, limited to -5
        (30.0, 15.0, 20.0, 10.0, 30.0, -5.0),
    ],
)
def test_keep_distance_by_hand(p, v, p_t, v_t, v_set, expected):
    assert keep_distance(p, v, p_t, v_t, 8.0, v_set, G) == pytest.approx(expected)


def test_stop_in_front_of_the_intersection_by_hand():
    delta = 3.75
    # far: x1 = 3.75 - 40 = -36.25, x2 = -10: sigma = 14.5 - 10 = 4.5 -> 5 - 4 = 1.0 (a_p = 10)
    assert stop_at(40.0, 10.0, delta, 30.0, G) == pytest.approx(1.0)
    # close: x1 = -6.25, x2 = -10: sigma = 2.5 - 10 = -7.5 -> -5 - 4 = -9, limited to -5
    assert stop_at(10.0, 10.0, delta, 30.0, G) == pytest.approx(-5.0)
    # on the surface (v = 0.4 (p - delta)): sigma = 0, a = -c1 x2 / c2 = -0.4 * 4 = -1.6
    assert stop_at(13.75, 4.0, delta, 30.0, G) == pytest.approx(-1.6)


def test_arrays_of_any_shape_give_the_elementwise_values():
    g = np.random.default_rng(0)
    p, v = g.uniform(5, 60, (7, 4)), g.uniform(0, 30, (7, 4))
    p_t, v_t = g.uniform(-10, 60, (7, 4)), g.uniform(0, 30, (7, 4))
    batch = keep_distance(p, v[:, :1], p_t, v_t, 8.0, 30.0, G)  # ego speed broadcast
    one = [
        [keep_distance(p[i, j], v[i, 0], p_t[i, j], v_t[i, j], 8.0, 30.0, G) for j in range(4)]
        for i in range(7)
    ]
    np.testing.assert_allclose(batch, np.array(one, dtype=float))
    assert batch.shape == (7, 4) and np.abs(batch).max() <= 5.0


def closed_loop(request, p, v, seconds, dt=0.02):
    """Integrate a vehicle under `request(p, v, t)` (distances to go); its (p, v) per step."""
    out = []
    for k in range(round(seconds / dt)):
        a = float(request(p, v, k * dt))
        v1 = max(v + a * dt, 0.0)
        p, v = p - 0.5 * (v + v1) * dt, v1
        out.append((p, v))
    return np.array(out)


def test_stop_comes_to_rest_before_the_line_without_crossing_it():
    path = closed_loop(lambda p, v, t: stop_at(p, v, 3.75, 30.0, G), 50.0, 12.0, 25.0)
    assert path[:, 0].min() > 3.75
    assert path[-1, 0] == pytest.approx(3.75, abs=0.05) and path[-1, 1] < 0.05


def test_keep_distance_settles_the_distance_behind_a_steady_target():
    # target at 10 m/s from 30 m; ego from 50 m at 15 m/s keeps d = 8 m of distance to go
    def request(p, v, t):
        return keep_distance(p, v, 30.0 - 10.0 * t, 10.0, 8.0, 30.0, G)

    path = closed_loop(request, 50.0, 15.0, 30.0)  # the last row is at t = 30 s
    assert path[-1, 0] - (30.0 - 10.0 * 30.0) == pytest.approx(8.0, abs=0.1)
    assert path[-1, 1] == pytest.approx(10.0, abs=0.05)


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"c1": 0.4}, "c1"),  # same sign as c2: the surface is unstable
        ({"c2": 0.0}, "c2"),
        ({"K": 0.0}, "K"),
        ({"mu": -1.0}, "mu"),
        ({"phi": -0.1}, "phi"),
        ({"a_max": 0.0}, "a_max"),
        ({"K": "fast"}, "K"),
        ({"gain": 1.0}, "gain"),
    ],
)
def test_bad_gains_are_refused_naming_the_key(changes, key):
    with pytest.raises(ValueError, match=key):
        SlidingModeParams.from_dict(changes)
