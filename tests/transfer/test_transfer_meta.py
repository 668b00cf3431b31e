"""Meta-MLEMTRL's choice between MLEMTRL's model and the empirical one (Algorithm 7)."""

from __future__ import annotations

import numpy as np
import pytest

from tram.transfer.estimate import TabularMLE, empirical_tabular, mix, tabular_log_likelihood
from tram.transfer.meta import meta_mix, meta_select, posterior_mlem


def test_ends_of_the_prior():
    rng = np.random.default_rng(0)
    a, b = np.zeros(3), np.ones(3)
    for ll_m, ll_e in [(-10.0, -1.0), (-1.0, -10.0), (-1e6, -2e6)]:
        assert posterior_mlem(ll_m, ll_e, 1.0) == 1.0  # MLEMTRL
        assert posterior_mlem(ll_m, ll_e, 0.0) == 0.0  # the empirical model
        assert meta_select(a, b, ll_m, ll_e, 1.0, rng) == (a, True)
        assert meta_select(a, b, ll_m, ll_e, 0.0, rng)[1] is False
        assert np.array_equal(meta_mix(a, b, ll_m, ll_e, 1.0), a)
        assert np.array_equal(meta_mix(a, b, ll_m, ll_e, 0.0), b)


def test_middle_prior():
    # equal likelihoods: the prior; log-likelihoods far outside exp's range still work
    assert posterior_mlem(-5e4, -5e4, 0.3) == pytest.approx(0.3)
    q = posterior_mlem(-1000.0, -1000.0 + np.log(3.0), 0.5)  # empirical 3x as likely
    assert q == pytest.approx(0.25)
    assert posterior_mlem(-1e5, -1e5 + 50, 0.9) < 1e-15
    assert np.allclose(meta_mix(np.zeros(2), np.ones(2), -1000.0, -1000.0 + np.log(3.0), 0.5), 0.75)
    rng = np.random.default_rng(1)
    picks = [meta_select("m", "e", 0.0, np.log(3.0), 0.5, rng)[1] for _ in range(4000)]
    assert np.mean(picks) == pytest.approx(0.25, abs=0.03)
    with pytest.raises(ValueError):
        posterior_mlem(0.0, 0.0, 1.5)


def test_tabular_meta_non_realisable_prefers_empirical_with_data():
    # outside the hull, the empirical model's likelihood wins as data grows (Section 7)
    rng = np.random.default_rng(2)
    P = rng.dirichlet(np.ones(3), size=(2, 3, 2))
    target = rng.dirichlet(np.ones(3), size=(3, 2))
    N = np.stack(
        [[rng.multinomial(2000, target[s, a]) for a in range(2)] for s in range(3)]
    ).astype(float)
    mle = TabularMLE(P)
    mu = mix(mle.solve(N), P)
    emp = empirical_tabular(N)
    ll_m, ll_e = tabular_log_likelihood(mu, N), tabular_log_likelihood(emp, N)
    assert ll_e > ll_m
    assert posterior_mlem(ll_m, ll_e, 0.5) < 1e-6
    mixed = meta_mix(mu, emp, ll_m, ll_e, 0.999999)
    assert np.allclose(mixed.sum(axis=-1), 1.0)
