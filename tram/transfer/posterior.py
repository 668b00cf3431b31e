"""Conjugate posteriors over models for the PSRL baseline (thesis Paper E; Osband et al. 2013).

PSRL samples one model from the posterior at every round and plans in it. Paper E equips it with

- tabular: a product-Dirichlet prior over the rows P[s, a, :] and, per (s, a), a Normal-Gamma
  prior NG(mu, lambda | mu0, kappa0, a0, b0) over the reward's mean mu and precision lambda
  (lambda ~ Gamma(a0, rate b0), mu | lambda ~ N(mu0, 1 / (kappa0 lambda))): `TabularPosterior`;
- linear-Gaussian: Bayesian multivariate linear regression [Minka 2000], x' = F z + e with
  z = [x; u], e ~ N(0, Sigma), under the matrix-normal inverse-Wishart prior
  Sigma ~ IW(Psi0, nu0), F | Sigma ~ MN(M0, Sigma, V0): `LinearGaussianPosterior`.

Both are conjugate, so the posterior is the prior's family with updated parameters, computed
from sufficient statistics: transition counts and per-(s, a) reward moments (tabular), and
`estimate.LinearGaussianStats` (linear), the same statistics MLEMTRL's estimator uses.
`sample(rng, n_samples)` draws several models at once, stacked on a leading axis, so that they
can go straight into `planning.value_iteration`, which is batched over models.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.stats import invwishart

from tram.transfer.estimate import LinearGaussianStats, TabularStats


class NormalGammaParams(NamedTuple):
    """NG(mu, lambda | mu, kappa, a, b) per (s, a), each (S, A)."""

    mu: np.ndarray
    kappa: np.ndarray
    a: np.ndarray
    b: np.ndarray


class MNIWParams(NamedTuple):
    """Sigma ~ IW(Psi, nu), F | Sigma ~ MN(M, Sigma, V); V = K^-1 (K the precision over z)."""

    M: np.ndarray  # (ds, dz)
    V: np.ndarray  # (dz, dz)
    Psi: np.ndarray  # (ds, ds)
    nu: float


def _rng(rng) -> np.random.Generator:
    # default_rng returns a Generator unchanged and seeds one from an int or None
    return np.random.default_rng(rng)


def _positive(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """value as a float array broadcast to shape, every entry finite and > 0."""
    arr = np.asarray(value, dtype=float)
    try:
        arr = np.broadcast_to(arr, shape).copy()
    except ValueError:
        raise ValueError(f"{name} must broadcast to {shape}, got shape {arr.shape}") from None
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be finite and > 0")
    return arr


def _finite(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    try:
        arr = np.broadcast_to(arr, shape).copy()
    except ValueError:
        raise ValueError(f"{name} must broadcast to {shape}, got shape {arr.shape}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _index(name: str, value, size: int) -> np.ndarray:
    """value as an int array with every entry in [0, size)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iub":
        if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{name} must hold integer indices, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= size):
        raise ValueError(f"{name} out of range: indices must lie in [0, {size})")
    return arr


def _sym(m: np.ndarray) -> np.ndarray:
    return 0.5 * (m + np.swapaxes(m, -1, -2))


def sample_dirichlet(concentration, rng, n_samples: int | None = None) -> np.ndarray:
    """Dirichlet draws along the last axis of `concentration`, all rows at once.

    Normalised Gamma draws, taken in log space as Gamma(c) = Gamma(c + 1) * U^(1/c): for small
    concentrations (a sparse prior, alpha << 1) plain Gamma(c) draws underflow to 0, and a row
    of zeros would normalise to NaN; the log form keeps every row a proper distribution.
    """
    c = np.asarray(concentration, dtype=float)
    shape = c.shape if n_samples is None else (n_samples, *c.shape)
    g = _rng(rng)
    log_g = np.log(g.gamma(c + 1.0, size=shape)) + np.log(1.0 - g.random(shape)) / c
    log_g -= log_g.max(axis=-1, keepdims=True)
    p = np.exp(log_g)
    return p / p.sum(axis=-1, keepdims=True)


# --------------------------------------------------------------------------------------------
# tabular
# --------------------------------------------------------------------------------------------


class TabularPosterior:
    """Product-Dirichlet transitions and product-Normal-Gamma rewards over S states, A actions.

    Prior: P[s, a, :] ~ Dir(alpha[s, a, :]) and (mu, lambda)[s, a] ~ NG(mu0, kappa0, a0, b0),
    independently over (s, a); the reward of (s, a) is N(mu, 1 / lambda). Every hyperparameter
    is a scalar or an array broadcasting to (S, A, S) (alpha) or (S, A) (the rest).

    The reward statistics are kept centred, (n, mean, M2 = sum (r - mean)^2) per (s, a), and
    batches are merged by Chan et al.'s pairwise formula: this is the same information as
    (n, sum r, sum r^2) (exposed as `reward_sum` and `reward_sq_sum`), but b_n needs the
    spread sum (r - mean)^2, and sum r^2 - (sum r)^2 / n computes it by cancellation (noise,
    even below 0, for the deterministic rewards common in tabular benchmarks).
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        alpha=1.0,
        mu0=0.0,
        kappa0=1.0,
        a0=1.0,
        b0=1.0,
    ):
        if int(n_states) != n_states or n_states < 1:
            raise ValueError(f"n_states must be a positive integer, got {n_states!r}")
        if int(n_actions) != n_actions or n_actions < 1:
            raise ValueError(f"n_actions must be a positive integer, got {n_actions!r}")
        self.n_states, self.n_actions = int(n_states), int(n_actions)
        sa = (self.n_states, self.n_actions)
        self.alpha = _positive("alpha", alpha, (*sa, self.n_states))
        self.mu0 = _finite("mu0", mu0, sa)
        self.kappa0 = _positive("kappa0", kappa0, sa)
        self.a0 = _positive("a0", a0, sa)
        self.b0 = _positive("b0", b0, sa)
        self.counts = np.zeros((*sa, self.n_states))
        self.reward_n = np.zeros(sa)
        self.reward_mean = np.zeros(sa)
        self.reward_m2 = np.zeros(sa)

    # ---- data ------------------------------------------------------------------------------

    def update(self, s, a, r, s_next) -> None:
        """Add a batch of transitions (s, a, r, s'): equal-shaped arrays, any number at once."""
        s = _index("s", s, self.n_states).reshape(-1)
        a = _index("a", a, self.n_actions).reshape(-1)
        s_next = _index("s_next", s_next, self.n_states).reshape(-1)
        r = np.asarray(r, dtype=float).reshape(-1)
        if not (len(s) == len(a) == len(r) == len(s_next)):
            raise ValueError(
                f"s, a, r and s_next must have the same number of entries, got "
                f"{len(s)}, {len(a)}, {len(r)} and {len(s_next)}"
            )
        if not np.all(np.isfinite(r)):
            raise ValueError("rewards r must be finite")
        if len(s) == 0:
            return
        np.add.at(self.counts, (s, a, s_next), 1.0)
        # this batch's per-(s, a) moments, then merged into the running ones
        k = s * self.n_actions + a
        size = self.n_states * self.n_actions
        nb = np.bincount(k, minlength=size).astype(float)
        mb = np.bincount(k, weights=r, minlength=size) / np.where(nb > 0, nb, 1.0)
        m2b = np.bincount(k, weights=(r - mb[k]) ** 2, minlength=size)
        nb, mb, m2b = (x.reshape(self.n_states, self.n_actions) for x in (nb, mb, m2b))
        n = self.reward_n
        total = n + nb
        seen = nb > 0
        delta = mb - self.reward_mean
        frac = np.where(seen, nb / np.where(seen, total, 1.0), 0.0)
        self.reward_mean = self.reward_mean + delta * frac
        self.reward_m2 = self.reward_m2 + m2b + delta**2 * n * frac
        self.reward_n = total

    def update_counts(self, counts) -> None:
        """Add transition counts N[s, a, s'] alone (a `TabularStats`, or the array): no rewards."""
        c = np.asarray(counts.counts if isinstance(counts, TabularStats) else counts, dtype=float)
        shape = self.counts.shape
        if c.shape != shape:
            raise ValueError(f"counts must be {shape}, got {c.shape}")
        if not np.all(np.isfinite(c)) or np.any(c < 0):
            raise ValueError("counts must be finite and nonnegative")
        self.counts = self.counts + c

    @property
    def reward_sum(self) -> np.ndarray:
        """sum r per (s, a)."""
        return self.reward_n * self.reward_mean

    @property
    def reward_sq_sum(self) -> np.ndarray:
        """sum r^2 per (s, a)."""
        return self.reward_m2 + self.reward_n * self.reward_mean**2

    # ---- posterior -------------------------------------------------------------------------

    def dirichlet(self) -> np.ndarray:
        """The posterior concentration alpha + N, (S, A, S)."""
        return self.alpha + self.counts

    def normal_gamma(self) -> NormalGammaParams:
        """The posterior NG parameters per (s, a), by the conjugate update for n rewards:

        kappa_n = kappa0 + n,  mu_n = (kappa0 mu0 + n rbar) / kappa_n,  a_n = a0 + n / 2,
        b_n = b0 + 1/2 sum (r - rbar)^2 + kappa0 n (rbar - mu0)^2 / (2 kappa_n).
        """
        n, rbar = self.reward_n, self.reward_mean
        kappa = self.kappa0 + n
        mu = (self.kappa0 * self.mu0 + n * rbar) / kappa
        a = self.a0 + 0.5 * n
        b = self.b0 + 0.5 * self.reward_m2 + self.kappa0 * n * (rbar - self.mu0) ** 2 / (2 * kappa)
        return NormalGammaParams(mu, kappa, a, b)

    def mean(self) -> tuple[np.ndarray, np.ndarray]:
        """The posterior mean model (P, R): Dirichlet means and the reward means mu_n."""
        c = self.dirichlet()
        return c / c.sum(axis=-1, keepdims=True), self.normal_gamma().mu.copy()

    def sample(self, rng=None, n_samples: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One model (P (S, A, S), R (S, A)) from the posterior; n_samples of them stacked.

        P's rows are Dirichlet draws; R is the sampled reward mean mu, drawn as
        lambda ~ Gamma(a_n, rate b_n), then mu ~ N(mu_n, 1 / (kappa_n lambda)).
        """
        g = _rng(rng)
        P = sample_dirichlet(self.dirichlet(), g, n_samples)
        mu, kappa, a, b = self.normal_gamma()
        shape = mu.shape if n_samples is None else (n_samples, *mu.shape)
        lam = g.gamma(a, 1.0 / b, size=shape)
        R = mu + g.standard_normal(shape) / np.sqrt(kappa * lam)
        return P, R


# --------------------------------------------------------------------------------------------
# linear-Gaussian
# --------------------------------------------------------------------------------------------


def split_dynamics(F, state_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) from F = [A B] (..., ds, ds + du): x' = A x + B u."""
    F = np.asarray(F)
    return F[..., :state_dim], F[..., state_dim:]


class LinearGaussianPosterior:
    """Bayesian multivariate linear regression x' = F z + e, z = [x; u], e ~ N(0, Sigma).

    Prior: Sigma ~ IW(Psi0, nu0) and F | Sigma ~ MN(M0, Sigma, V0), i.e. vec(F) ~
    N(vec(M0), V0 (x) Sigma): Sigma is the row (output) covariance, V0 (dz, dz) the column one.
    Defaults M0 = 0, V0 = V0_scale I, Psi0 = Psi0_scale I, nu0 = ds + 2 (the smallest integer
    for which E[Sigma] = Psi0 / (nu0 - ds - 1) exists, so the prior mean is Psi0 itself).
    V0_scale = 1 gives each entry of F a prior standard deviation of about 1 (in units of the
    noise's), wide for the stable dynamics of the thesis's linear benchmarks.

    Conjugate update with the statistics S_zz, S_yz = S_zy', S_yy, n (K0 = V0^-1):
    K_n = K0 + S_zz (V_n = K_n^-1), M_n = (M0 K0 + S_yz) V_n, nu_n = nu0 + n,
    Psi_n = Psi0 + S_yy + M0 K0 M0' - M_n K_n M_n'.
    """

    def __init__(
        self,
        state_dim: int,
        input_dim: int,
        M0=None,
        V0_scale: float = 1.0,
        Psi0_scale: float = 1.0,
        nu0: float | None = None,
    ):
        if int(state_dim) != state_dim or state_dim < 1:
            raise ValueError(f"state_dim must be a positive integer, got {state_dim!r}")
        if int(input_dim) != input_dim or input_dim < 0:
            raise ValueError(f"input_dim must be a nonnegative integer, got {input_dim!r}")
        self.ds, self.du = int(state_dim), int(input_dim)
        self.dz = self.ds + self.du
        if M0 is not None and np.shape(M0) != (self.ds, self.dz):
            raise ValueError(f"M0 must be ({self.ds}, {self.dz}), got shape {np.shape(M0)}")
        self.M0 = _finite("M0", 0.0 if M0 is None else M0, (self.ds, self.dz))
        v0 = float(_positive("V0_scale", V0_scale, ()))
        psi0 = float(_positive("Psi0_scale", Psi0_scale, ()))
        self.K0 = np.eye(self.dz) / v0  # V0^-1
        self.Psi0 = psi0 * np.eye(self.ds)
        self.nu0 = float(self.ds + 2 if nu0 is None else nu0)
        if not np.isfinite(self.nu0) or self.nu0 <= self.ds - 1:
            raise ValueError(f"nu0 must exceed state_dim - 1 = {self.ds - 1}, got {nu0!r}")
        self.stats = LinearGaussianStats(
            np.zeros((self.dz, self.dz)), np.zeros((self.dz, self.ds)), np.zeros((self.ds,) * 2), 0
        )
        self._cache: tuple[MNIWParams, np.ndarray] | None = None

    @property
    def V0(self) -> np.ndarray:
        return np.linalg.inv(self.K0)

    # ---- data ------------------------------------------------------------------------------

    def update(self, stats: LinearGaussianStats) -> None:
        """Add the sufficient statistics of a batch of transitions (they accumulate)."""
        for name, shape in (
            ("szz", (self.dz, self.dz)),
            ("szy", (self.dz, self.ds)),
            ("syy", (self.ds, self.ds)),
        ):
            m = np.asarray(getattr(stats, name, None), dtype=float)
            if m.shape != shape:
                raise ValueError(f"stats.{name} must be {shape}, got shape {m.shape}")
            if not np.all(np.isfinite(m)):
                raise ValueError(f"stats.{name} must be finite")
        if int(stats.n) != stats.n or stats.n < 0:
            raise ValueError(f"stats.n must be a nonnegative integer, got {stats.n!r}")
        self.stats = self.stats + LinearGaussianStats(
            np.asarray(stats.szz, dtype=float),
            np.asarray(stats.szy, dtype=float),
            np.asarray(stats.syy, dtype=float),
            int(stats.n),
        )
        self._cache = None

    def update_transitions(self, x, u, x_next) -> None:
        """Add transitions x -> x' under u directly: x, x' (n, ds), u (n, du)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.shape[1] != self.ds:
            raise ValueError(f"x must be (n, {self.ds}), got shape {x.shape}")
        n = len(x)
        u = np.asarray(u, dtype=float)
        if u.size != n * self.du:
            raise ValueError(f"u must be (n, {self.du}) with n = {n}, got shape {u.shape}")
        y = np.atleast_2d(np.asarray(x_next, dtype=float))
        if y.shape != x.shape:
            raise ValueError(f"x_next must have x's shape {x.shape}, got {y.shape}")
        self.update(LinearGaussianStats.from_transitions(x, u.reshape(n, self.du), y))

    # ---- posterior -------------------------------------------------------------------------

    def _posterior(self) -> tuple[MNIWParams, np.ndarray]:
        """(params, lower Cholesky factor of K_n), by Cholesky solves rather than inverses."""
        if self._cache is None:
            st = self.stats
            K = _sym(self.K0 + st.szz)
            cf = cho_factor(K, lower=True)
            rhs = self.K0 @ self.M0.T + st.szy  # (M0 K0 + S_yz)'
            Mt = cho_solve(cf, rhs)  # M_n' = K_n^-1 (K0 M0' + S_zy)
            M = Mt.T
            # Psi_n = Psi0 + S_yy + M0 K0 M0' - M_n K_n M_n', and M_n K_n M_n' = M_n rhs
            Psi = _sym(self.Psi0 + st.syy + self.M0 @ self.K0 @ self.M0.T - M @ rhs)
            V = _sym(cho_solve(cf, np.eye(self.dz)))
            L = np.tril(cf[0])
            self._cache = (MNIWParams(M, V, Psi, self.nu0 + st.n), L)
        return self._cache

    def posterior(self) -> MNIWParams:
        """The posterior MNIW parameters (M_n, V_n, Psi_n, nu_n)."""
        p, _ = self._posterior()
        return MNIWParams(p.M.copy(), p.V.copy(), p.Psi.copy(), p.nu)

    def mean(self) -> tuple[np.ndarray, np.ndarray]:
        """(E[F], E[Sigma]) = (M_n, Psi_n / (nu_n - ds - 1)); the latter needs nu_n > ds + 1."""
        p, _ = self._posterior()
        if p.nu <= self.ds + 1:
            raise ValueError(
                f"E[Sigma] needs nu_n > state_dim + 1 = {self.ds + 1}, got nu_n = {p.nu}"
            )
        return p.M.copy(), p.Psi / (p.nu - self.ds - 1)

    def sample(self, rng=None, n_samples: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One model (F (ds, dz), Sigma (ds, ds)) from the posterior; n_samples stacked.

        Sigma ~ IW(Psi_n, nu_n), then F = M_n + chol(Sigma) Z C' with Z standard normal and
        C C' = V_n: C = L^-T for K_n = L L', by a triangular solve, not by inverting K_n.
        """
        g = _rng(rng)
        p, L = self._posterior()
        m = 1 if n_samples is None else int(n_samples)
        sig = invwishart(df=p.nu, scale=p.Psi).rvs(size=m, random_state=g)
        sig = _sym(np.asarray(sig, dtype=float).reshape(m, self.ds, self.ds))
        Z = g.standard_normal((m, self.ds, self.dz))
        Ct = solve_triangular(L, np.eye(self.dz), lower=True)  # C' = L^-1
        F = p.M + np.linalg.cholesky(sig) @ Z @ Ct
        if n_samples is None:
            return F[0], sig[0]
        return F, sig

    def split(self, F) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) from F = [A B]."""
        return split_dynamics(F, self.ds)
