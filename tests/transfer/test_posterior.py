"""PSRL's conjugate posteriors: updates against hand-computed conjugate formulas, sampling."""

from __future__ import annotations

import numpy as np
import pytest

from tram.transfer.estimate import LinearGaussianStats, TabularStats
from tram.transfer.posterior import (
    LinearGaussianPosterior,
    TabularPosterior,
    sample_dirichlet,
    split_dynamics,
)

# --------------------------------------------------------------------------------------------
# tabular: reference formulas written out transition by transition
# --------------------------------------------------------------------------------------------


def _ng_by_loops(S, A, s, a, r, mu0, kappa0, a0, b0):
    """NG posterior per (s, a) from the textbook update (Murphy 2007, eqs. 86-89), by loops."""
    out = {}
    for i in range(S):
        for j in range(A):
            rs = [float(rr) for ss, aa, rr in zip(s, a, r) if ss == i and aa == j]
            n = len(rs)
            rbar = sum(rs) / n if n else 0.0
            kn = kappa0 + n
            mun = (kappa0 * mu0 + n * rbar) / kn
            an = a0 + n / 2
            bn = (
                b0
                + 0.5 * sum((x - rbar) ** 2 for x in rs)
                + kappa0 * n * (rbar - mu0) ** 2 / (2 * kn)
            )
            out[i, j] = (mun, kn, an, bn)
    return out


def test_tabular_three_transitions_by_hand():
    post = TabularPosterior(2, 1)  # alpha = 1, NG(mu0=0, kappa0=1, a0=1, b0=1)
    post.update(s=[0, 0, 1], a=[0, 0, 0], r=[1.0, 2.0, 3.0], s_next=[1, 1, 0])
    # counts: (0,0) -> s'=1 twice; (1,0) -> s'=0 once
    assert post.dirichlet().tolist() == [[[1.0, 3.0]], [[2.0, 1.0]]]
    mu, kappa, a, b = post.normal_gamma()
    # (0,0): r = 1, 2: n = 2, rbar = 1.5, kappa = 3, mu = 3/3 = 1, a = 2,
    #        b = 1 + 0.5 * 0.5 + 1 * 2 * 1.5^2 / (2 * 3) = 2
    # (1,0): r = 3: n = 1, kappa = 2, mu = 3/2, a = 1.5, b = 1 + 0 + 1 * 1 * 9 / (2 * 2) = 3.25
    assert np.allclose(mu, [[1.0], [1.5]])
    assert np.allclose(kappa, [[3.0], [2.0]])
    assert np.allclose(a, [[2.0], [1.5]])
    assert np.allclose(b, [[2.0], [3.25]])
    P, R = post.mean()
    assert np.allclose(P, [[[0.25, 0.75]], [[2 / 3, 1 / 3]]]) and np.allclose(R, mu)
    assert np.allclose(post.reward_sum, [[3.0], [3.0]])
    assert np.allclose(post.reward_sq_sum, [[5.0], [9.0]])


def test_tabular_update_matches_loop_formulas_with_a_nontrivial_prior():
    rng = np.random.default_rng(0)
    S, A, T = 3, 2, 40
    s, a, sn = rng.integers(0, S, T), rng.integers(0, A, T), rng.integers(0, S, T)
    r = rng.normal(2.0, 1.5, T)
    alpha = rng.uniform(0.1, 2.0, (S, A, S))
    mu0, kappa0, a0, b0 = -0.5, 0.7, 2.0, 0.3
    post = TabularPosterior(S, A, alpha=alpha, mu0=mu0, kappa0=kappa0, a0=a0, b0=b0)
    post.update(s, a, r, sn)
    conc = alpha.copy()
    for ss, aa, tt in zip(s, a, sn):
        conc[ss, aa, tt] += 1.0
    assert np.allclose(post.dirichlet(), conc)
    ref = _ng_by_loops(S, A, s, a, r, mu0, kappa0, a0, b0)
    got = post.normal_gamma()
    for (i, j), vals in ref.items():
        assert np.allclose([x[i, j] for x in got], vals), (i, j)
    # the alternative (uncentred) form of b_n: b0 + 1/2 (sum r^2 + kappa0 mu0^2 - kappa_n mu_n^2)
    alt = b0 + 0.5 * (post.reward_sq_sum + kappa0 * mu0**2 - got.kappa * got.mu**2)
    assert np.allclose(got.b, alt)


def test_tabular_batched_equals_sequential():
    rng = np.random.default_rng(1)
    S, A, T = 4, 3, 200
    s, a, sn = rng.integers(0, S, T), rng.integers(0, A, T), rng.integers(0, S, T)
    r = rng.normal(5.0, 0.1, T)
    whole, seq, chunks = (TabularPosterior(S, A, mu0=1.0) for _ in range(3))
    whole.update(s, a, r, sn)
    for i in range(T):
        seq.update(s[i], a[i], r[i], sn[i])  # scalars are a batch of one
    for lo, hi in [(0, 7), (7, 7), (7, 120), (120, 200)]:  # includes an empty batch
        chunks.update(s[lo:hi], a[lo:hi], r[lo:hi], sn[lo:hi])
    for other in (seq, chunks):
        assert np.array_equal(other.dirichlet(), whole.dirichlet())
        for x, y in zip(other.normal_gamma(), whole.normal_gamma()):
            assert np.allclose(x, y, rtol=1e-12, atol=1e-12)


def test_tabular_update_counts_matches_transitions():
    s, a, sn = [0, 1, 1, 2], [1, 0, 0, 1], [2, 2, 2, 0]
    a_post, b_post = TabularPosterior(3, 2), TabularPosterior(3, 2)
    a_post.update(s, a, np.zeros(4), sn)
    b_post.update_counts(TabularStats.from_transitions(s, a, sn, 3, 2))
    assert np.array_equal(a_post.dirichlet(), b_post.dirichlet())


def test_tabular_sample_mean_approaches_posterior_mean():
    post = TabularPosterior(3, 2, alpha=0.5, mu0=1.0, kappa0=2.0, a0=3.0, b0=2.0)
    rng = np.random.default_rng(2)
    T = 30
    post.update(
        rng.integers(0, 3, T), rng.integers(0, 2, T), rng.normal(0, 1, T), rng.integers(0, 3, T)
    )
    N = 20_000
    P, R = post.sample(np.random.default_rng(3), n_samples=N)
    assert P.shape == (N, 3, 2, 3) and R.shape == (N, 3, 2)
    assert np.all(P >= 0) and np.allclose(P.sum(-1), 1.0)
    conc = post.dirichlet()
    c0 = conc.sum(-1, keepdims=True)
    p_mean = conc / c0
    p_sd = np.sqrt(p_mean * (1 - p_mean) / (c0 + 1))  # Dirichlet marginal variance
    assert np.all(np.abs(P.mean(0) - p_mean) < 5 * p_sd / np.sqrt(N))
    mu, kappa, a, b = post.normal_gamma()
    r_sd = np.sqrt(b / (kappa * (a - 1)))  # marginal of mu: Student-t, 2a dof
    assert np.all(np.abs(R.mean(0) - mu) < 5 * r_sd / np.sqrt(N))
    # the spreads too: they tell the precision's rate b_n from a scale, and kappa_n's place
    assert np.allclose(P.var(0), p_sd**2, rtol=0.1) and np.allclose(R.var(0), r_sd**2, rtol=0.1)
    assert np.allclose(post.mean()[0], p_mean) and np.allclose(post.mean()[1], mu)
    # single draws have the model's own shape, and a seed gives the same draw
    P1, R1 = post.sample(7)
    P2, R2 = post.sample(np.random.default_rng(7))
    assert P1.shape == (3, 2, 3) and np.array_equal(P1, P2) and np.array_equal(R1, R2)


def test_sparse_dirichlet_rows_stay_distributions():
    # Gamma(1e-3) draws underflow to 0; the log-space draw keeps every row summing to one
    P = sample_dirichlet(np.full((50, 4), 1e-3), np.random.default_rng(4), n_samples=20)
    assert np.all(np.isfinite(P)) and np.allclose(P.sum(-1), 1.0)


def test_tabular_posterior_concentrates_on_the_truth():
    rng = np.random.default_rng(5)
    S, A, T = 4, 2, 40_000
    P_true = rng.dirichlet(np.ones(S), size=(S, A))
    R_true = rng.normal(0.0, 1.0, (S, A))
    noise = 0.5
    s, a = rng.integers(0, S, T), rng.integers(0, A, T)
    u = rng.random(T)
    sn = (u[:, None] > np.cumsum(P_true[s, a], axis=1)).sum(axis=1)  # inverse-CDF draws
    r = R_true[s, a] + noise * rng.standard_normal(T)
    post = TabularPosterior(S, A)
    post.update(s, a, r, sn)
    P_mean, R_mean = post.mean()
    assert np.max(np.abs(P_mean - P_true)) < 0.03
    assert np.max(np.abs(R_mean - R_true)) < 0.03
    P, R = post.sample(np.random.default_rng(6), n_samples=5)
    assert np.max(np.abs(P - P_true)) < 0.05
    assert np.max(np.abs(R - R_true)) < 0.05
    _, _, an, bn = post.normal_gamma()
    assert np.allclose(an / bn, 1 / noise**2, rtol=0.1)  # E[lambda] -> the noise's precision


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_states": 0, "n_actions": 2}, "n_states"),
        ({"n_states": 2, "n_actions": 0}, "n_actions"),
        ({"n_states": 2, "n_actions": 2, "alpha": -1.0}, "alpha"),
        ({"n_states": 2, "n_actions": 2, "alpha": 0.0}, "alpha"),
        ({"n_states": 2, "n_actions": 2, "alpha": np.ones((3, 2, 2))}, "alpha must broadcast"),
        ({"n_states": 2, "n_actions": 2, "kappa0": 0.0}, "kappa0"),
        ({"n_states": 2, "n_actions": 2, "a0": -1.0}, "a0"),
        ({"n_states": 2, "n_actions": 2, "b0": np.nan}, "b0"),
        ({"n_states": 2, "n_actions": 2, "mu0": np.inf}, "mu0"),
    ],
)
def test_tabular_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TabularPosterior(**kwargs)


@pytest.mark.parametrize(
    "batch, match",
    [
        (([0, 2], [0, 0], [1.0, 1.0], [0, 1]), "s out of range"),
        (([0, -1], [0, 0], [1.0, 1.0], [0, 1]), "s out of range"),
        (([0, 1], [0, 2], [1.0, 1.0], [0, 1]), "a out of range"),
        (([0, 1], [0, 1], [1.0, 1.0], [0, 5]), "s_next out of range"),
        (([0.5, 1], [0, 1], [1.0, 1.0], [0, 1]), "s must hold integer"),
        (([0, 1], [0, 1], [1.0], [0, 1]), "same number of entries"),
        (([0, 1], [0, 1], [1.0, np.nan], [0, 1]), "finite"),
    ],
)
def test_tabular_bad_update(batch, match):
    post = TabularPosterior(2, 2)
    before = post.dirichlet().copy()
    with pytest.raises(ValueError, match=match):
        post.update(*batch)
    assert np.array_equal(post.dirichlet(), before) and post.reward_n.sum() == 0


def test_tabular_bad_counts():
    post = TabularPosterior(2, 2)
    with pytest.raises(ValueError, match="counts must be"):
        post.update_counts(np.ones((2, 2, 3)))
    with pytest.raises(ValueError, match="nonnegative"):
        post.update_counts(-np.ones((2, 2, 2)))


# --------------------------------------------------------------------------------------------
# linear-Gaussian
# --------------------------------------------------------------------------------------------


def _stats(z, y) -> LinearGaussianStats:
    """S_zz, S_zy, S_yy by explicit sums of outer products over the transitions."""
    dz, ds = z.shape[1], y.shape[1]
    szz, szy, syy = np.zeros((dz, dz)), np.zeros((dz, ds)), np.zeros((ds, ds))
    for zi, yi in zip(z, y):
        szz += np.outer(zi, zi)
        szy += np.outer(zi, yi)
        syy += np.outer(yi, yi)
    return LinearGaussianStats(szz, szy, syy, len(z))


def test_linear_three_transitions_by_hand():
    # ds = du = 1; z = [x; u]: (1, 0) -> 1, (0, 1) -> 2, (1, 1) -> 2
    z = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    y = np.array([[1.0], [2.0], [2.0]])
    post = LinearGaussianPosterior(1, 1)  # M0 = 0, V0 = I, Psi0 = 1, nu0 = 3
    post.update(_stats(z, y))
    M, V, Psi, nu = post.posterior()
    # S_zz = [[2, 1], [1, 2]], S_yz = [3, 4], S_yy = 9
    # K_n = I + S_zz = [[3, 1], [1, 3]], V_n = [[3, -1], [-1, 3]] / 8
    assert np.allclose(V, np.array([[3.0, -1.0], [-1.0, 3.0]]) / 8)
    # M_n = S_yz V_n = [9 - 4, -3 + 12] / 8 = [5/8, 9/8]
    assert np.allclose(M, [[5 / 8, 9 / 8]])
    # Psi_n = 1 + 9 + 0 - M_n K_n M_n' = 10 - M_n S_zy = 10 - (15 + 36) / 8 = 29/8
    assert np.allclose(Psi, [[29 / 8]])
    assert nu == 6.0
    F_mean, S_mean = post.mean()
    assert np.allclose(F_mean, M) and np.allclose(S_mean, [[29 / 8 / (6 - 1 - 1)]])


def test_linear_update_matches_completed_square_form():
    """Against an independent form: Psi_n = Psi0 + sum_i e_i e_i' + (M_n - M0) K0 (M_n - M0)',
    e_i = x'_i - M_n z_i (the residuals), and M_n from the normal equations of the ridge
    regression min sum |x' - F z|^2 + tr((F - M0) K0 (F - M0)'), solved with explicit inverses."""
    rng = np.random.default_rng(8)
    ds, du, T = 2, 3, 4
    dz = ds + du
    z, y = rng.normal(size=(T, dz)), rng.normal(size=(T, ds))
    M0 = rng.normal(size=(ds, dz))
    v0, psi0, nu0 = 2.5, 0.4, 7.0
    post = LinearGaussianPosterior(ds, du, M0=M0, V0_scale=v0, Psi0_scale=psi0, nu0=nu0)
    post.update(_stats(z, y))
    M, V, Psi, nu = post.posterior()
    K0 = np.eye(dz) / v0
    Kn = K0 + sum(np.outer(zi, zi) for zi in z)
    Mn = (M0 @ K0 + sum(np.outer(yi, zi) for zi, yi in zip(z, y))) @ np.linalg.inv(Kn)
    Psin = psi0 * np.eye(ds) + (Mn - M0) @ K0 @ (Mn - M0).T
    for zi, yi in zip(z, y):
        e = yi - Mn @ zi
        Psin += np.outer(e, e)
    assert np.allclose(V, np.linalg.inv(Kn)) and np.allclose(M, Mn) and np.allclose(Psi, Psin)
    assert nu == nu0 + T
    assert np.allclose(post.V0, v0 * np.eye(dz))


def test_linear_batched_equals_sequential():
    rng = np.random.default_rng(9)
    ds, du, T = 2, 1, 30
    x, u, xn = rng.normal(size=(T, ds)), rng.normal(size=(T, du)), rng.normal(size=(T, ds))
    whole, seq = LinearGaussianPosterior(ds, du), LinearGaussianPosterior(ds, du)
    whole.update(LinearGaussianStats.from_transitions(x, u, xn))
    for i in range(T):
        seq.update(LinearGaussianStats.from_transitions(x[i : i + 1], u[i : i + 1], xn[i : i + 1]))
    via_transitions = LinearGaussianPosterior(ds, du)
    via_transitions.update_transitions(x[:10], u[:10], xn[:10])
    via_transitions.update_transitions(x[10:], u[10:], xn[10:])
    for other in (seq, via_transitions):
        for p, q in zip(other.posterior(), whole.posterior()):
            assert np.allclose(p, q, rtol=1e-10, atol=1e-12)


def test_linear_sample_mean_approaches_posterior_mean():
    rng = np.random.default_rng(10)
    ds, du, T = 2, 1, 5
    post = LinearGaussianPosterior(ds, du, Psi0_scale=0.5)
    post.update_transitions(
        rng.normal(size=(T, ds)), rng.normal(size=(T, du)), rng.normal(size=(T, ds))
    )
    M, V, Psi, nu = post.posterior()  # nu = 4 + 5 = 9 > ds + 3: Sigma's variance exists
    N = 20_000
    F, Sig = post.sample(np.random.default_rng(11), n_samples=N)
    assert F.shape == (N, ds, ds + du) and Sig.shape == (N, ds, ds)
    ES = Psi / (nu - ds - 1)
    # Var F_ij = E[Sigma_ii] V_jj; Var Sigma_ii = 2 Psi_ii^2 / ((nu - d - 1)^2 (nu - d - 3))
    f_sd = np.sqrt(np.outer(np.diag(ES), np.diag(V)))
    assert np.all(np.abs(F.mean(0) - M) < 5 * f_sd / np.sqrt(N))
    s_sd = np.sqrt(2 * np.diag(Psi) ** 2 / ((nu - ds - 1) ** 2 * (nu - ds - 3)))
    assert np.all(np.abs(np.diag(Sig.mean(0)) - np.diag(ES)) < 5 * s_sd / np.sqrt(N))
    assert np.allclose(Sig.mean(0), ES, atol=5 * s_sd.max() / np.sqrt(N))
    # the spread of F matches V_n (x) E[Sigma] too, up to Monte-Carlo error
    assert np.allclose(F.std(0), f_sd, rtol=0.05)
    F_mean, S_mean = post.mean()
    assert np.allclose(F_mean, M) and np.allclose(S_mean, ES)
    F1, S1 = post.sample(3)
    assert F1.shape == (ds, ds + du) and S1.shape == (ds, ds)
    assert np.all(np.linalg.eigvalsh(S1) > 0)


def test_linear_posterior_concentrates_on_the_truth():
    rng = np.random.default_rng(12)
    ds, du, T = 3, 2, 20_000
    A = np.array([[0.9, 0.1, 0.0], [0.0, 0.8, 0.2], [0.1, 0.0, 0.7]])
    B = np.array([[1.0, 0.0], [0.5, -0.5], [0.0, 1.0]])
    L = np.array([[0.3, 0.0, 0.0], [0.1, 0.2, 0.0], [0.0, -0.1, 0.25]])
    Sigma = L @ L.T
    x, u = rng.normal(size=(T, ds)), rng.normal(size=(T, du))
    xn = x @ A.T + u @ B.T + rng.normal(size=(T, ds)) @ L.T
    post = LinearGaussianPosterior(ds, du)
    post.update(LinearGaussianStats.from_transitions(x, u, xn))
    F_mean, S_mean = post.mean()
    A_hat, B_hat = post.split(F_mean)
    assert np.max(np.abs(A_hat - A)) < 0.01 and np.max(np.abs(B_hat - B)) < 0.01
    assert np.max(np.abs(S_mean - Sigma)) < 0.005
    F, Sig = post.sample(np.random.default_rng(13), n_samples=5)
    A_s, B_s = split_dynamics(F, ds)
    assert A_s.shape == (5, ds, ds) and B_s.shape == (5, ds, du)
    assert np.max(np.abs(A_s - A)) < 0.015 and np.max(np.abs(B_s - B)) < 0.015
    assert np.max(np.abs(Sig - Sigma)) < 0.01


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"state_dim": 0, "input_dim": 1}, "state_dim"),
        ({"state_dim": 2, "input_dim": -1}, "input_dim"),
        ({"state_dim": 2, "input_dim": 1, "M0": np.zeros((2, 2))}, r"M0 must be \(2, 3\)"),
        ({"state_dim": 2, "input_dim": 1, "V0_scale": 0.0}, "V0_scale"),
        ({"state_dim": 2, "input_dim": 1, "Psi0_scale": -1.0}, "Psi0_scale"),
        ({"state_dim": 2, "input_dim": 1, "nu0": 1.0}, "nu0 must exceed"),
    ],
)
def test_linear_bad_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LinearGaussianPosterior(**kwargs)


def test_linear_bad_update_and_mean():
    post = LinearGaussianPosterior(2, 1)
    good = LinearGaussianStats(np.eye(3), np.zeros((3, 2)), np.eye(2), 1)
    with pytest.raises(ValueError, match=r"stats.szz must be \(3, 3\)"):
        post.update(LinearGaussianStats(np.eye(2), good.szy, good.syy, 1))
    with pytest.raises(ValueError, match=r"stats.szy must be \(3, 2\)"):
        post.update(LinearGaussianStats(good.szz, np.zeros((2, 3)), good.syy, 1))
    with pytest.raises(ValueError, match="stats.n"):
        post.update(LinearGaussianStats(good.szz, good.szy, good.syy, -1))
    with pytest.raises(ValueError, match="x must be"):
        post.update_transitions(np.zeros((4, 3)), np.zeros((4, 1)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="u must be"):
        post.update_transitions(np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 2)))
    assert post.stats.n == 0  # nothing was added
    # nu0 = ds = 2 is a proper prior, but E[Sigma] needs nu_n > ds + 1
    thin = LinearGaussianPosterior(2, 1, nu0=2.0)
    with pytest.raises(ValueError, match="nu_n > state_dim"):
        thin.mean()
    thin.update(LinearGaussianStats(np.eye(3), np.zeros((3, 2)), np.eye(2), 2))
    assert np.allclose(thin.mean()[1], (np.eye(2) + np.eye(2)) / (4 - 3))
