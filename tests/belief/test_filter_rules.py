"""Particle-filter rules against hand-computed values, on the default backend (numba where
installed) and the numpy path: Algorithm 4's weight update, ESS and resampling threshold,
Algorithm 3's initialisation.

Particles are set up so the prediction step leaves them where they are (standing cars that
yield: v = 0 and a negative stop-line term keep v' = 0, p' = p), with xi = 0 and sigma_a = 0,
so every weight below follows from the Gaussian sensor model (D.13-D.14, D.18) by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from tram.belief import FilterParams, ParticleFilter
from tram.belief import streams as pf_streams
from tram.sim import rng as crng

EGO_FAR = np.array([[60.0, 50.0, 5.0, 0.0]])  # ego far from the zone (never cleared)
CAR_ID = 7
P0 = np.array([30.0, 31.0, 32.0, 33.0])  # particle positions of the one tracked car
PRIOR = np.array([0.1, 0.2, 0.3, 0.4])
# observation p_hat = 31, v_hat = 0, sigma_p = 2: log-likelihood -((p - 31) / 2)^2 / 2
LL = np.array([-0.125, 0.0, -0.125, -0.5])


@pytest.fixture(params=["auto", "numpy"])
def backend(request):
    return request.param


def _filter(backend: str = "auto", **overrides) -> ParticleFilter:
    prm = FilterParams(
        n_particles=4,
        xi=0.0,
        sigma_a=0.0,
        backend=backend,
        **{"resample_threshold": 0.0, **overrides},
    )
    pf = ParticleFilter(prm, num_envs=1, n_cars=1, seed=5)
    s = pf.state
    s.ids[0, 0] = CAR_ID
    s.age[0, 0] = 3
    s.p[0, :, 0] = P0
    s.v[0] = 0.0
    s.yld[0] = True
    s.inv_vdes[0] = 1.0 / 5.0
    s.k_ab[0] = 1.0 / (2.0 * np.sqrt(prm.a_max * 2.0))
    s.logw[0] = np.log(PRIOR)
    return pf


def _observe(pf: ParticleFilter, p_hat: float = 31.0, v_hat: float = 0.0):
    cars = np.array([[[p_hat, v_hat]]])
    return pf.update(cars, np.array([[CAR_ID]]), np.array([[True]]), EGO_FAR)


def test_default_backend_is_the_kernel_when_numba_is_installed():
    pytest.importorskip("numba")
    assert _filter().backend == "numba" and _filter("numpy").backend == "numpy"


def test_standing_particles_stay_put(backend):
    s = _observe(_filter(backend))
    np.testing.assert_array_equal(s.p[0, :, 0], P0)
    np.testing.assert_array_equal(s.v[0, :, 0], 0.0)
    assert s.yld[0].all() and s.age[0, 0] == 4 and s.ids[0, 0] == CAR_ID


def test_weights_carry_the_prior_between_resamplings(backend):
    # Alg. 4 with carry_weights (default): w' = w * likelihood / sum
    s = _observe(_filter(backend))
    expect = PRIOR * np.exp(LL)
    expect /= expect.sum()
    np.testing.assert_allclose(np.exp(s.logw[0]), expect, rtol=1e-9)
    np.testing.assert_allclose(s.logw[0], np.log(expect), rtol=1e-9)
    assert not s.resampled[0]


def test_literal_algorithm_drops_the_prior(backend):
    # carry_weights = False (Alg. 4 l. 14 read literally): w' = likelihood / sum
    s = _observe(_filter(backend, carry_weights=False))
    expect = np.exp(LL) / np.exp(LL).sum()
    np.testing.assert_allclose(np.exp(s.logw[0]), expect, rtol=1e-9)


def test_velocity_enters_the_likelihood_with_sigma_v(backend):
    # v_hat = 1, sigma_v = 0.5: every particle (v = 0) gets -(1 / 0.5)^2 / 2 = -2 more: same
    # normalised weights; with v differing per particle the velocity term decides
    pf = _filter(backend, sigma_v=0.5)
    pf.state.v[0, :, 0] = 0.0
    s = _observe(pf, v_hat=1.0)
    expect = PRIOR * np.exp(LL)
    np.testing.assert_allclose(np.exp(s.logw[0]), expect / expect.sum(), rtol=1e-9)
    pf = _filter(backend, sigma_p=1e6)  # positions uninformative
    pf.state.p[0, :, 0] = 31.0
    s = _observe(pf, v_hat=0.0)
    np.testing.assert_allclose(np.exp(s.logw[0]), PRIOR, rtol=1e-9)


def _posterior_ess() -> float:
    w = PRIOR * np.exp(LL)
    w /= w.sum()
    return float(1.0 / (w * w).sum())


def test_ess_is_one_over_sum_of_squared_weights(backend):
    s = _observe(_filter(backend))
    assert s.ess[0] == pytest.approx(_posterior_ess(), rel=1e-9)
    # w = [0.1109, 0.2514, 0.3328, 0.3049]: sum w^2 = 0.2792
    assert _posterior_ess() == pytest.approx(3.5815, abs=1e-4)


@pytest.mark.parametrize("margin, resampled", [(+0.01, True), (-0.01, False)])
def test_resampling_happens_exactly_below_the_threshold(margin, resampled, backend):
    # Alg. 4 l. 19: resample where ESS < M_threshold
    ess = _posterior_ess()
    pf = _filter(backend, resample_threshold=ess + margin)
    steps, key = int(pf.steps[0]), pf.keys.copy()
    s = _observe(pf)
    assert bool(s.resampled[0]) is resampled
    if not resampled:
        np.testing.assert_array_equal(s.p[0, :, 0], P0)
        return
    # systematic resampling by hand: particle k takes the first i with (u0 + k) / M < cum[i]
    w = PRIOR * np.exp(LL)
    cum = np.cumsum(w / w.sum())
    u0 = float(crng.uniform(key, pf_streams.T_PF_RESAMPLE, np.array([steps]), 0)[0])
    expect = [P0[min(int(np.sum(cum <= (u0 + k) / 4)), 3)] for k in range(4)]
    np.testing.assert_array_equal(s.p[0, :, 0], expect)
    np.testing.assert_allclose(np.exp(s.logw[0]), 0.25, rtol=1e-12)  # uniform after resampling


def test_new_car_is_initialised_around_its_first_observation_half_and_half(backend):
    # Algorithm 3 with resample_on_new_car: the old car's particles are resampled first (w = 1/M
    # holds for the joint particles), the new car starts at N(p_hat, sigma_p^2), N(v_hat, sigma_v^2)
    prm = FilterParams(n_particles=4, xi=0.0, sigma_a=0.0, resample_threshold=0.0, backend=backend)
    pf = ParticleFilter(prm, num_envs=1, n_cars=2, seed=5)
    key, steps = pf.keys.copy(), pf.steps.copy()
    cars = np.array([[[20.0, 3.0], [-1.0, -1.0]]])
    s = pf.update(cars, np.array([[11, -1]]), np.array([[True, False]]), EGO_FAR)
    b = np.arange(4, dtype=np.uint64) * np.uint64(2)  # coordinates m N + n for car n = 0
    zp, zv = crng.normal_pair_icdf(key, pf_streams.T_PF_INIT_PV, steps, b)
    np.testing.assert_allclose(s.p[0, :, 0], 20.0 + 2.0 * zp, rtol=1e-12)
    np.testing.assert_allclose(s.v[0, :, 0], np.maximum(3.0 + 1.0 * zv, 0.0), rtol=1e-12)
    u_vdes = crng.uniform(key, pf_streams.T_PF_INIT_VDES, steps, b)
    u_ab = crng.uniform(key, pf_streams.T_PF_INIT_AB, steps, b)
    np.testing.assert_allclose(1.0 / s.inv_vdes[0, :, 0], 2.0 + 5.0 * u_vdes, rtol=1e-12)
    ab = 0.5 + 3.5 * u_ab
    np.testing.assert_allclose(s.k_ab[0, :, 0], 1.0 / (2.0 * np.sqrt(0.73 * ab)), rtol=1e-12)
    u_order = crng.uniform(key, pf_streams.T_PF_INIT_ORDER, steps, b)
    # the two particles with the largest u_order yield, the other two take way
    np.testing.assert_array_equal(s.yld[0, :, 0], np.argsort(np.argsort(u_order)) >= 2)
    assert s.ids[0].tolist() == [11, -1] and s.age[0, 0] == 0
    np.testing.assert_allclose(np.exp(s.logw[0]), 0.25, rtol=1e-12)
    assert s.resampled[0]
