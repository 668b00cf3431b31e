import numpy as np
import pytest

from tram.sim.idm import desired_gap, idm, idm_free, idm_interaction


def test_free_road_term_d10():
    assert idm_free(5.0, 5.0, 0.73, 4.0) == pytest.approx(0.0)
    assert idm_free(0.0, 5.0, 0.73, 4.0) == pytest.approx(0.73)
    # 0.73 * (1 - 0.5**4) = 0.73 * 0.9375
    assert idm_free(2.5, 5.0, 0.73, 4.0) == pytest.approx(0.684375)
    assert idm_free(6.0, 3.0, 0.73, 2.0) == pytest.approx(0.73 * (1 - 4.0))  # general delta


def test_interaction_term_d9_stop_line():
    # v = 5, leader at rest (dv = 5), d = 20, alpha_b = 2:
    # d* = 2 + 5*1.5 + 25 / (2*sqrt(1.46)) = 19.84507; a = -0.73 * (19.84507/20)**2
    assert desired_gap(5.0, 5.0, 0.73, 2.0, 2.0, 1.5) == pytest.approx(19.84507, abs=1e-5)
    assert idm_interaction(5.0, 5.0, 20.0, 0.73, 2.0, 2.0, 1.5) == pytest.approx(
        -0.718734, abs=1e-6
    )


def test_interaction_term_faster_leader_and_standstill():
    # v = 3, leader faster by 1 m/s, alpha_b = 0.5: d* = 6.5 - 3/(2*sqrt(0.365)) = 4.01718
    assert idm_interaction(3.0, -1.0, 10.0, 0.73, 0.5, 2.0, 1.5) == pytest.approx(
        -0.117806, abs=1e-6
    )
    # at standstill d* = d0: a = -a_max (d0/d)^2
    assert idm_interaction(0.0, 0.0, 4.0, 0.73, 1.0, 2.0, 1.5) == pytest.approx(-0.73 / 4)
    # a much faster leader never adds braking beyond the d0 term (dynamic part floored at 0)
    assert idm_interaction(2.0, -20.0, 4.0, 0.73, 1.0, 2.0, 1.5) == pytest.approx(-0.73 / 4)


def test_full_idm_is_sum_and_vectorised():
    v = np.array([0.0, 2.0, 5.0, 7.0])
    dv = np.array([0.0, 1.0, -1.0, 7.0])
    d = np.array([5.0, 10.0, 30.0, 12.0])
    ab = np.array([0.5, 1.0, 2.0, 4.0])
    full = idm(v, dv, d, 5.0, 0.73, ab, 4.0, 2.0, 1.5)
    parts = [
        idm_free(v[i], 5.0, 0.73, 4.0) + idm_interaction(v[i], dv[i], d[i], 0.73, ab[i], 2.0, 1.5)
        for i in range(4)
    ]
    np.testing.assert_allclose(full, parts, rtol=1e-12)
    assert full.shape == (4,)
