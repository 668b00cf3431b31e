"""MLEMTRL's model estimation: Clarabel (certified optimum) against SLSQP (the paper's optimiser)."""

from __future__ import annotations

import numpy as np
import pytest

from tram.transfer.estimate import (
    LinearGaussianMLE,
    LinearGaussianStats,
    TabularMLE,
    TabularStats,
    empirical_linear,
    empirical_tabular,
    in_convex_hull,
    linear_log_likelihood,
    mix,
    realisability_gap,
    tabular_log_likelihood,
)


def _random_sources(rng, k=3, s=4, a=2):
    return rng.dirichlet(np.ones(s), size=(k, s, a))


def _counts(rng, T, n):
    s, a, _ = T.shape
    return np.stack([[rng.multinomial(n, T[i, j]) for j in range(a)] for i in range(s)]).astype(
        float
    )


@pytest.mark.parametrize("seed", range(5))
def test_tabular_clarabel_and_slsqp_agree(seed):
    rng = np.random.default_rng(seed)
    P = _random_sources(rng)
    target = rng.dirichlet(np.ones(4), size=(4, 2))  # generally outside the hull
    N = _counts(rng, target, int(rng.integers(5, 200)))
    mle_c, mle_s = TabularMLE(P), TabularMLE(P, method="slsqp")
    w_c, w_s = mle_c.solve(N), mle_s.solve(N)
    assert np.all(w_c >= 0) and np.isclose(w_c.sum(), 1.0)
    assert np.allclose(w_c, w_s, atol=1e-5)
    ll_c, ll_s = mle_c.log_likelihood(w_c, N), mle_s.log_likelihood(w_s, N)
    assert ll_c == pytest.approx(ll_s, abs=1e-5 * max(1.0, abs(ll_s)))
    # the certified optimum is at least as good as any other point of the simplex
    for w in rng.dirichlet(np.ones(3), size=20):
        assert mle_c.log_likelihood(w, N) <= ll_c + 1e-7


@pytest.mark.parametrize("w_true", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.3, 0.2]])
def test_tabular_realisable_target_is_recovered(w_true):
    rng = np.random.default_rng(1)
    P = _random_sources(rng)
    T = mix(w_true, P)
    assert in_convex_hull(T, P)
    N = _counts(rng, T, 50_000)
    for method in ("clarabel", "slsqp"):
        w = TabularMLE(P, method=method).solve(TabularStats(N))
        assert np.allclose(w, w_true, atol=0.02), (method, w)


def test_tabular_problem_is_compiled_once_and_resolved():
    rng = np.random.default_rng(2)
    P = _random_sources(rng)
    mle = TabularMLE(P)
    problem = mle._problem
    w_a = mle.solve(_counts(rng, P[0], 2000))
    w_b = mle.solve(_counts(rng, P[2], 2000))
    assert mle._problem is problem and problem.is_dcp(dpp=True)
    assert w_a.argmax() == 0 and w_b.argmax() == 2


def test_tabular_stats_and_bad_counts():
    stats = TabularStats.from_transitions([0, 0, 1], [1, 1, 0], [1, 1, 0], 2, 2)
    assert stats.counts[0, 1, 1] == 2 and stats.counts[1, 0, 0] == 1 and stats.counts.sum() == 3
    P = np.zeros((2, 2, 2, 2))
    P[..., 0] = 1.0  # every source: always to state 0
    with pytest.raises(ValueError, match="probability 0"):
        TabularMLE(P).solve(stats)
    with pytest.raises(ValueError, match="counts must be"):
        TabularMLE(P).solve(np.zeros((3, 2, 2)))
    # no data: the weights stay where they were
    assert np.allclose(TabularMLE(P).solve(np.zeros((2, 2, 2))), 0.5)


def test_tabular_log_likelihood_and_empirical_model():
    N = np.array([[[3.0, 1.0]], [[0.0, 0.0]]])  # S=2, A=1
    emp = empirical_tabular(N)
    assert np.allclose(emp[0, 0], [0.75, 0.25]) and np.allclose(emp[1, 0], [0.5, 0.5])
    assert tabular_log_likelihood(emp, N) == pytest.approx(3 * np.log(0.75) + np.log(0.25))
    # the empirical model is the unconstrained MLE
    other = np.array([[[0.6, 0.4]], [[0.5, 0.5]]])
    assert tabular_log_likelihood(other, N) < tabular_log_likelihood(emp, N)
    assert tabular_log_likelihood(np.array([[[1.0, 0.0]], [[1.0, 0.0]]]), N) == -np.inf


def _linear_sources(rng, k=3, ds=3, da=1):
    A = np.eye(ds) + 0.1 * rng.standard_normal((k, ds, ds))
    B = rng.standard_normal((k, ds, da))
    return A, B


def _linear_data(rng, A, B, sigma, n):
    ds, da = B.shape
    x = rng.standard_normal((n, ds))
    u = rng.standard_normal((n, da))
    noise = rng.multivariate_normal(np.zeros(ds), sigma, size=n)
    return x, u, x @ A.T + u @ B.T + noise


@pytest.mark.parametrize("seed", range(4))
def test_linear_clarabel_and_slsqp_agree(seed):
    rng = np.random.default_rng(seed)
    A, B = _linear_sources(rng)
    L = 0.3 * rng.standard_normal((3, 3))
    sigma = L @ L.T + 0.05 * np.eye(3)
    At = np.eye(3) + 0.1 * rng.standard_normal((3, 3))  # not a mixture
    Bt = rng.standard_normal((3, 1))
    stats = LinearGaussianStats.from_transitions(*_linear_data(rng, At, Bt, sigma, 50))
    mle_c = LinearGaussianMLE(A, B, sigma)
    mle_s = LinearGaussianMLE(A, B, sigma, method="slsqp")
    w_c, w_s = mle_c.solve(stats), mle_s.solve(stats)
    assert np.allclose(w_c, w_s, atol=1e-5)
    ll_c, ll_s = mle_c.log_likelihood(w_c, stats), mle_s.log_likelihood(w_s, stats)
    assert ll_c == pytest.approx(ll_s, abs=1e-5 * max(1.0, abs(ll_s)))
    for w in rng.dirichlet(np.ones(3), size=20):
        assert mle_c.log_likelihood(w, stats) <= ll_c + 1e-7


def test_linear_realisable_target_is_recovered():
    rng = np.random.default_rng(7)
    A, B = _linear_sources(rng)
    sigma = 0.01 * np.eye(3)
    w_true = np.array([0.2, 0.0, 0.8])
    stats = LinearGaussianStats.from_transitions(
        *_linear_data(rng, mix(w_true, A), mix(w_true, B), sigma, 2000)
    )
    for method in ("clarabel", "slsqp"):
        w = LinearGaussianMLE(A, B, sigma, method=method).solve(stats)
        assert np.allclose(w, w_true, atol=0.01), (method, w)
    assert in_convex_hull(
        np.hstack([mix(w_true, A), mix(w_true, B)]), np.concatenate([A, B], axis=2)
    )


def test_linear_log_likelihood_matches_direct_sum():
    rng = np.random.default_rng(3)
    A, B = _linear_sources(rng, k=1)
    sigma = np.diag([0.1, 0.2, 0.3])
    x, u, y = _linear_data(rng, A[0], B[0], sigma, 40)
    stats = LinearGaussianStats.from_transitions(x[:25], u[:25], y[:25]) + (
        LinearGaussianStats.from_transitions(x[25:], u[25:], y[25:])
    )
    F = np.hstack([A[0], B[0]])
    v = y - np.hstack([x, u]) @ F.T
    si = np.linalg.inv(sigma)
    direct = -0.5 * np.einsum("ni,ij,nj->", v, si, v) - 0.5 * 40 * np.log(
        np.linalg.det(2 * np.pi * sigma)
    )
    assert linear_log_likelihood(F, sigma, stats) == pytest.approx(direct)
    F_hat, _ = empirical_linear(stats)
    assert linear_log_likelihood(F_hat, sigma, stats) >= linear_log_likelihood(F, sigma, stats)


def test_linear_per_source_covariance_needs_slsqp():
    rng = np.random.default_rng(4)
    A, B = _linear_sources(rng, k=2)
    sigmas = np.stack([0.05 * np.eye(3), 0.5 * np.eye(3)])
    with pytest.raises(ValueError, match="slsqp"):
        LinearGaussianMLE(A, B, sigmas)
    stats = LinearGaussianStats.from_transitions(*_linear_data(rng, A[1], B[1], sigmas[1], 3000))
    mle = LinearGaussianMLE(A, B, sigmas, method="slsqp")
    w = mle.solve(stats)
    assert w[1] > 0.98
    for v in rng.dirichlet(np.ones(2), size=20):
        assert mle.log_likelihood(v, stats) <= mle.log_likelihood(w, stats) + 1e-6


def test_convex_hull_in_and_out():
    rng = np.random.default_rng(5)
    P = _random_sources(rng)
    inside = mix([0.1, 0.6, 0.3], P)
    assert in_convex_hull(inside, P)
    assert in_convex_hull(P[2], P)
    gap, w = realisability_gap(inside, P)
    assert gap == pytest.approx(0.0, abs=1e-9) and np.allclose(w, [0.1, 0.6, 0.3], atol=1e-6)
    outside = rng.dirichlet(np.ones(4), size=(4, 2))
    assert not in_convex_hull(outside, P)
    assert realisability_gap(outside, P)[0] > 0.01
    # a point: 1-D hull [0, 1]
    assert in_convex_hull([0.5], [[0.0], [1.0]]) and not in_convex_hull([1.5], [[0.0], [1.0]])
    assert realisability_gap([1.5], [[0.0], [1.0]])[0] == pytest.approx(0.5)


def test_a_failed_clarabel_solve_falls_back_to_slsqp_and_is_counted(monkeypatch):
    """cvxpy/Clarabel can fail outright on near-degenerate data (seen at 1e5 Chain steps):
    the estimator then answers with SLSQP from its last weights instead of ending the run."""
    import tram.transfer.estimate as E

    rng = np.random.default_rng(3)
    P = rng.dirichlet(np.ones(4), size=(3, 4, 2))  # (K, S, A, S)
    counts = rng.integers(0, 20, size=(4, 2, 4)).astype(float)
    A = rng.standard_normal((3, 2, 2)) * 0.3
    B = rng.standard_normal((3, 2, 1))
    x = rng.standard_normal((50, 2))
    u = rng.standard_normal((50, 1))
    stats = LinearGaussianStats.from_transitions(x, u, x @ A[0].T + u @ B[0].T)
    want_t = TabularMLE(P, method="slsqp").solve(counts)
    want_l = LinearGaussianMLE(A, B, np.eye(2), method="slsqp").solve(stats)

    def fail(problem, w):
        raise E.ClarabelFailed("Clarabel did not solve the MLE (last status: optimal)")

    monkeypatch.setattr(E, "_solve_clarabel", fail)
    tab = TabularMLE(P)
    lin = LinearGaussianMLE(A, B, np.eye(2))
    assert np.allclose(tab.solve(counts), want_t, atol=1e-8) and tab.fallbacks == 1
    assert np.allclose(lin.solve(stats), want_l, atol=1e-8) and lin.fallbacks == 1
