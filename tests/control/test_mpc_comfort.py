"""p_comf (Paper B §5.4) and the fallback plan (maximum comfortable braking)."""

from __future__ import annotations

import numpy as np

from tram.control.mpc import MPCParams, comfort_sigma, fallback_plan, p_comf, rollout

PRM = MPCParams()
N = PRM.horizon


def test_sigma_and_p_comf_by_hand():
    # sigma = Q^a a_max^2 (N + 1) / N + R^j j_comf^2 = 25 * 101 / 100 + 100
    assert comfort_sigma(PRM) == 25.0 * 101 / 100 + 100.0
    a = np.ones((1, N + 1))  # 1 m/s^2 throughout, no jerk: (100 + 1) / (sigma N)
    j = np.zeros((1, N))
    assert p_comf(a, j, PRM)[0] == (N + 1) / (comfort_sigma(PRM) * N)
    j = np.full((1, N), 2.0)  # and 2 m/s^3: + 4 N
    assert p_comf(a, j, PRM)[0] == (N + 1 + 4 * N) / (comfort_sigma(PRM) * N)
    # the most uncomfortable plan sigma counts is 1; beyond it p_comf stays 1
    worst = p_comf(np.full((2, N + 1), 5.0), np.array([[10.0] * N, [40.0] * N]), PRM)
    np.testing.assert_allclose(worst, [1.0, 1.0])
    weighted = MPCParams(comfort_qa=2.0, comfort_rj=0.0)
    assert p_comf(a, j, weighted)[0] == 2.0 * (N + 1) / (comfort_sigma(weighted) * N)


def test_fallback_brakes_comfortably_and_stops_at_zero_speed():
    x0 = np.array([[0.0, 5.0, 0.0], [0.0, 20.0, 2.0], [0.0, 0.0, 0.0], [0.0, 3.0, -5.0]])
    p, v, a, j = fallback_plan(x0, PRM)
    assert np.all(v >= 0.0) and np.all(a >= -5.0 - 1e-12)
    assert np.all(np.diff(p, axis=1) >= 0.0)  # never backwards
    # 5 m/s: stops within the horizon and stays at rest
    assert v[0, -1] == 0.0 and a[0, -1] == 0.0
    # 20 m/s: decelerates at 5 m/s^2 once reached at 10 m/s^3 (2 -> -5 takes 0.7 s = 21 steps)
    assert np.all(np.abs(j[1, :21]) <= 10.0 + 1e-9)
    np.testing.assert_allclose(a[1, 22:], -5.0)
    # at rest it stays at rest
    assert np.all(p[2] == 0.0) and np.all(v[2] == 0.0)
    # B.5c holds at every step but the one where the speed reaches 0
    pr, vr, ar = rollout(x0[1:2], j[1:2], PRM)
    np.testing.assert_allclose(pr, p[1:2], atol=1e-9)
    np.testing.assert_allclose(vr, v[1:2], atol=1e-9)
