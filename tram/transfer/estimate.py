"""MLEMTRL stage 1: the maximum-likelihood mixture of source models (thesis Paper E, E.2-E.7).

The estimated model is the mixture of the source models' *parameters*, mu = sum_k w_k mu_k
(Algorithm 6, line 5), with w on the simplex:

- tabular: P(w)[s,a,s'] = sum_k w_k P_k[s,a,s']; the data are the target's transition counts
  N[s,a,s'] and the log-likelihood (E.4 without the multinomial coefficients, which do not
  depend on w) is L(w) = sum N log P(w), concave in w.
- linear-Gaussian: x' = F(w) z + noise, z = [x; u], F(w) = sum_k w_k [A_k B_k], noise
  N(0, Sigma). With one shared Sigma, L(w) is a concave quadratic in w computed from the
  sufficient statistics S_zz = sum z z', S_zy = sum z x'', S_yy = sum x' x'' and n. With one
  covariance per source, the mixture's covariance is sum_k w_k Sigma_k (the same mixture of
  parameters); L(w) is then not concave, so only `method="slsqp"` (the paper's optimiser) takes it.

`TabularMLE` and `LinearGaussianMLE` compile the cvxpy problem once, the data entering as
`cp.Parameter`s (DPP), and re-solve it with Clarabel for each new `solve(stats)`;
`method="slsqp"` runs scipy's SLSQP, as in the paper, from the previous weights.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy.optimize import minimize

from tram.sim.convex import in_convex_hull, project_simplex, realisability_gap

__all__ = ["in_convex_hull", "realisability_gap"]  # re-exported: the hull is the sim layer's

_LOG_2PI = float(np.log(2.0 * np.pi))
# Clarabel's defaults (1e-8) leave w off by ~1e-5 on a flat likelihood; 1e-12 makes the optimum
# agree with SLSQP's to ~1e-6 at the cost of a few more interior-point steps. Where 1e-12 is
# beyond double precision Clarabel stops "almost solved" (cvxpy: optimal_inaccurate); the reduced
# tolerances below (defaults 5e-5) keep that answer within 1e-9 too, so it is accepted quietly.
CLARABEL_OPTIONS = {
    "tol_gap_abs": 1e-12,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-12,
    "tol_ktratio": 1e-10,
    "reduced_tol_gap_abs": 1e-9,
    "reduced_tol_gap_rel": 1e-9,
    "reduced_tol_feas": 1e-9,
    "reduced_tol_ktratio": 1e-7,
}


#: Clarabel's own defaults: the retry when the tight tolerances stall (a rare "failed" on
#: near-degenerate counts, e.g. weights on a face of the simplex)
CLARABEL_RETRY: dict[str, float] = {}


def _solve_clarabel(problem: cp.Problem, w: cp.Variable) -> np.ndarray:
    for options in (CLARABEL_OPTIONS, CLARABEL_RETRY):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            try:
                # cvxpy 1.9 warm-starts Clarabel by updating the last solver in place, and
                # such a re-solve can fail outright ("Solver 'CLARABEL' failed") where a
                # fresh one succeeds (the same counts: 1 of 20 without, 20 of 20 with this)
                problem.solve(solver=cp.CLARABEL, warm_start=False, **options)
            except cp.error.SolverError:
                continue
        if w.value is not None and problem.status in ("optimal", "optimal_inaccurate"):
            return project_simplex(np.asarray(w.value))
    raise ClarabelFailed(f"Clarabel did not solve the MLE (last status: {problem.status})")


class ClarabelFailed(RuntimeError):
    """Both Clarabel attempts failed: the estimators fall back to SLSQP from the last weights
    and count it (`fallbacks`), so a run goes on with the paper's own optimiser."""


# --------------------------------------------------------------------------------------------
# sufficient statistics
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TabularStats:
    """Transition counts N[s, a, s'] of the target's data."""

    counts: np.ndarray

    @classmethod
    def from_transitions(cls, s, a, s_next, n_states: int, n_actions: int) -> TabularStats:
        counts = np.zeros((n_states, n_actions, n_states))
        np.add.at(counts, (np.asarray(s), np.asarray(a), np.asarray(s_next)), 1.0)
        return cls(counts)


@dataclass(frozen=True)
class LinearGaussianStats:
    """Sufficient statistics of transitions x -> x' under action u, with z = [x; u]."""

    szz: np.ndarray  # (dz, dz): sum z z'
    szy: np.ndarray  # (dz, ds): sum z x''
    syy: np.ndarray  # (ds, ds): sum x' x''
    n: int

    @classmethod
    def from_transitions(cls, x, u, x_next) -> LinearGaussianStats:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.asarray(u, dtype=float).reshape(len(x), -1)
        y = np.atleast_2d(np.asarray(x_next, dtype=float))
        z = np.hstack([x, u])
        return cls(z.T @ z, z.T @ y, y.T @ y, len(x))

    def __add__(self, other: LinearGaussianStats) -> LinearGaussianStats:
        return LinearGaussianStats(
            self.szz + other.szz, self.szy + other.szy, self.syy + other.syy, self.n + other.n
        )


# --------------------------------------------------------------------------------------------
# log-likelihoods and mixtures
# --------------------------------------------------------------------------------------------


def mix(weights, models) -> np.ndarray:
    """sum_k w_k models[k] (models stacked on axis 0)."""
    return np.tensordot(np.asarray(weights, dtype=float), np.asarray(models, dtype=float), axes=1)


def tabular_log_likelihood(P, counts) -> float:
    """sum N log P, with 0 log 0 = 0 (-inf where a count falls on a zero probability)."""
    P = np.asarray(P, dtype=float)
    counts = np.asarray(counts, dtype=float)
    seen = counts > 0
    if np.any(P[seen] <= 0):
        return -np.inf
    return float(np.sum(counts[seen] * np.log(P[seen])))


def empirical_tabular(counts) -> np.ndarray:
    """The empirical (maximum-likelihood) model N / n(s,a); unvisited (s, a) get uniform rows."""
    counts = np.asarray(counts, dtype=float)
    n = counts.sum(axis=-1, keepdims=True)
    uniform = np.full_like(counts, 1.0 / counts.shape[-1])
    return np.where(n > 0, counts / np.where(n > 0, n, 1.0), uniform)


def linear_log_likelihood(F, sigma, stats: LinearGaussianStats) -> float:
    """Gaussian log-likelihood of the transitions under x' = F z + N(0, sigma)."""
    F = np.asarray(F, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    si = np.linalg.inv(sigma)
    # sum_i (y - F z)' Si (y - F z) = tr(Si S_yy) - 2 tr(Si F S_zy) + tr(F' Si F S_zz)
    quad = (
        np.trace(si @ stats.syy)
        - 2.0 * np.trace(si @ F @ stats.szy)
        + np.trace(F.T @ si @ F @ stats.szz)
    )
    _, logdet = np.linalg.slogdet(sigma)
    ds = sigma.shape[0]
    return float(-0.5 * quad - 0.5 * stats.n * (logdet + ds * _LOG_2PI))


def empirical_linear(
    stats: LinearGaussianStats, ridge: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares model F_hat = S_yz S_zz^-1 and its residual covariance (the target's own MLE)."""
    dz = stats.szz.shape[0]
    F = np.linalg.solve(stats.szz + ridge * np.eye(dz), stats.szy).T
    resid = stats.syy - F @ stats.szy - stats.szy.T @ F.T + F @ stats.szz @ F.T
    return F, resid / max(stats.n, 1)


def _check_simplex_start(w0, k: int) -> np.ndarray:
    if w0 is None:
        return np.full(k, 1.0 / k)
    w0 = np.clip(np.asarray(w0, dtype=float), 0.0, None)
    if w0.shape != (k,) or w0.sum() <= 0:
        raise ValueError(f"w0 must be {k} nonnegative weights, not all zero")
    return w0 / w0.sum()


def _slsqp(fun_grad, w0: np.ndarray) -> np.ndarray:
    k = len(w0)
    res = minimize(
        fun_grad,
        w0,
        jac=True,
        method="SLSQP",
        bounds=[(0.0, 1.0)] * k,
        constraints=[{"type": "eq", "fun": lambda w: np.sum(w) - 1.0, "jac": lambda w: np.ones(k)}],
        options={"ftol": 1e-14, "maxiter": 2000},
    )
    return project_simplex(res.x)


# --------------------------------------------------------------------------------------------
# tabular
# --------------------------------------------------------------------------------------------


class TabularMLE:
    """argmax_{w in simplex} sum N log(sum_k w_k P_k), for fixed sources P (K, S, A, S).

    The sources are constants of the compiled problem; the counts (normalised to sum 1, which
    leaves the argmax unchanged and keeps the solver well scaled) are a nonnegative parameter.
    Entries where every source is zero are left out (a count there makes every w impossible).
    """

    def __init__(self, sources, method: str = "clarabel"):
        if method not in ("clarabel", "slsqp"):
            raise ValueError(f"method must be 'clarabel' or 'slsqp', not {method!r}")
        P = np.asarray(sources, dtype=float)
        if P.ndim != 4 or P.shape[1] != P.shape[3]:
            raise ValueError(f"sources must be (K, S, A, S), got shape {P.shape}")
        self.method = method
        self.sources = P
        self.k = P.shape[0]
        flat = P.reshape(self.k, -1)  # (K, S*A*S)
        self._support = np.flatnonzero(flat.max(axis=0) > 0)
        self._X = flat[:, self._support].T  # (E, K)
        self.w = np.full(self.k, 1.0 / self.k)
        self.fallbacks = 0  # solves where Clarabel failed and SLSQP answered (ClarabelFailed)
        if method == "clarabel":
            self._wvar = cp.Variable(self.k, nonneg=True)
            self._n = cp.Parameter(len(self._support), nonneg=True)
            objective = cp.Maximize(self._n @ cp.log(self._X @ self._wvar))
            self._problem = cp.Problem(objective, [cp.sum(self._wvar) == 1])
            assert self._problem.is_dcp(dpp=True)

    def _flat_counts(self, stats) -> tuple[np.ndarray, float]:
        counts = np.asarray(stats.counts if isinstance(stats, TabularStats) else stats, dtype=float)
        if counts.shape != self.sources.shape[1:]:
            raise ValueError(f"counts must be {self.sources.shape[1:]}, got {counts.shape}")
        if np.any(counts < 0):
            raise ValueError("counts must be nonnegative")
        flat = counts.reshape(-1)
        off = np.delete(flat, self._support)
        if np.any(off > 0):
            raise ValueError(
                "a transition was observed that every source model gives probability 0"
            )
        return flat[self._support], float(flat.sum())

    def log_likelihood(self, w, stats) -> float:
        counts = np.asarray(stats.counts if isinstance(stats, TabularStats) else stats, dtype=float)
        return tabular_log_likelihood(mix(w, self.sources), counts)

    def solve(self, stats, w0=None) -> np.ndarray:
        """The ML weights for these counts (SLSQP starts at w0, by default the last solution)."""
        n, total = self._flat_counts(stats)
        if total == 0:
            self.w = _check_simplex_start(w0, self.k) if w0 is not None else self.w
            return self.w.copy()
        nn = n / total
        w = None
        if self.method == "clarabel":
            self._n.value = nn
            try:
                w = _solve_clarabel(self._problem, self._wvar)
            except ClarabelFailed:
                self.fallbacks += 1
        if w is None:
            seen = nn > 0
            X, c = self._X[seen], nn[seen]

            def fun_grad(w):
                m = np.maximum(X @ w, 1e-300)
                return -float(c @ np.log(m)), -(X.T @ (c / m))

            start = _check_simplex_start(w0, self.k) if w0 is not None else self.w
            # SLSQP needs a start where the likelihood is finite
            if np.any(X @ start <= 0):
                start = np.full(self.k, 1.0 / self.k)
            w = _slsqp(fun_grad, start)
        self.w = w
        return w.copy()


# --------------------------------------------------------------------------------------------
# linear-Gaussian
# --------------------------------------------------------------------------------------------


def _psd_factor(m: np.ndarray) -> np.ndarray:
    """C with C C' = m for a symmetric PSD m (eigendecomposition; tolerates singular m)."""
    vals, vecs = np.linalg.eigh(0.5 * (m + m.T))
    return vecs * np.sqrt(np.clip(vals, 0.0, None))


class LinearGaussianMLE:
    """argmax_w log N(x' ; sum_k w_k [A_k B_k] z, Sigma) over the target's transitions.

    A (K, ds, ds), B (K, ds, da); sigma (ds, ds) shared, or (K, ds, ds) one per source (then
    the mixture's covariance is sum_k w_k Sigma_k and only method="slsqp" applies).
    With a shared Sigma, L(w) = const + b'w - 1/2 |M w|^2 where b_k = tr(Si F_k S_zy) and the
    columns of M are vec(W F_k C), Si = W'W, S_zz = C C'; b and M are the cvxpy parameters.
    """

    def __init__(self, A, B, sigma, method: str = "clarabel"):
        if method not in ("clarabel", "slsqp"):
            raise ValueError(f"method must be 'clarabel' or 'slsqp', not {method!r}")
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        if B.ndim == 2:
            B = B[:, :, None]
        if A.ndim != 3 or B.ndim != 3 or A.shape[0] != B.shape[0] or A.shape[1] != B.shape[1]:
            raise ValueError(
                f"A must be (K, ds, ds) and B (K, ds, da), got {A.shape} and {B.shape}"
            )
        self.k, self.ds, self.da = B.shape
        self.F = np.concatenate([A, B], axis=2)  # (K, ds, dz)
        sigma = np.asarray(sigma, dtype=float)
        self.per_source = sigma.ndim == 3
        if self.per_source and method != "slsqp":
            raise ValueError(
                "one covariance per source makes the likelihood non-concave in w: use method='slsqp'"
            )
        self.sigma = sigma
        self.method = method
        self.w = np.full(self.k, 1.0 / self.k)
        self.fallbacks = 0  # solves where Clarabel failed and SLSQP answered (ClarabelFailed)
        if not self.per_source:
            self._si = np.linalg.inv(sigma)
            self._W = np.linalg.cholesky(self._si).T  # W'W = Si
        if method == "clarabel":
            dz = self.ds + self.da
            self._wvar = cp.Variable(self.k, nonneg=True)
            self._b = cp.Parameter(self.k)
            self._M = cp.Parameter((self.ds * dz, self.k))
            objective = cp.Maximize(
                self._b @ self._wvar - 0.5 * cp.sum_squares(self._M @ self._wvar)
            )
            self._problem = cp.Problem(objective, [cp.sum(self._wvar) == 1])
            assert self._problem.is_dcp(dpp=True)

    def model(self, w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, Sigma) of the mixture with weights w."""
        F = mix(w, self.F)
        sigma = mix(w, self.sigma) if self.per_source else self.sigma
        return F[:, : self.ds], F[:, self.ds :], sigma

    def log_likelihood(self, w, stats: LinearGaussianStats) -> float:
        A, B, sigma = self.model(w)
        return linear_log_likelihood(np.hstack([A, B]), sigma, stats)

    def _quadratic(self, stats: LinearGaussianStats) -> tuple[np.ndarray, np.ndarray]:
        b = np.array([np.trace(self._si @ Fk @ stats.szy) for Fk in self.F])
        C = _psd_factor(stats.szz)
        M = np.stack([(self._W @ Fk @ C).reshape(-1) for Fk in self.F], axis=1)
        return b, M

    def solve(self, stats: LinearGaussianStats, w0=None) -> np.ndarray:
        if stats.n == 0:
            self.w = _check_simplex_start(w0, self.k) if w0 is not None else self.w
            return self.w.copy()
        start = _check_simplex_start(w0, self.k) if w0 is not None else self.w
        if self.per_source:
            w = self._slsqp_per_source(stats, start)
        else:
            b, M = self._quadratic(stats)
            scale = 1.0 / stats.n  # the argmax is unchanged; keeps the solver well scaled
            w = None
            if self.method == "clarabel":
                self._b.value = b * scale
                self._M.value = M * np.sqrt(scale)
                try:
                    w = _solve_clarabel(self._problem, self._wvar)
                except ClarabelFailed:
                    self.fallbacks += 1
            if w is None:
                G = (M.T @ M) * scale
                bs = b * scale
                w = _slsqp(lambda w: (-(bs @ w) + 0.5 * w @ G @ w, -bs + G @ w), start)
        self.w = w
        return w.copy()

    def _slsqp_per_source(self, stats: LinearGaussianStats, start: np.ndarray) -> np.ndarray:
        scale = 1.0 / stats.n

        def fun(w):
            return -self.log_likelihood(w, stats) * scale

        def fun_grad(w):
            A, B, sigma = self.model(w)
            F = np.hstack([A, B])
            si = np.linalg.inv(sigma)
            # E = sum_i v v' with v = y - F z; dL/dF = Si (S_yz - F S_zz); dL/dSigma = 1/2 Si (E - n Sigma) Si
            E = stats.syy - F @ stats.szy - stats.szy.T @ F.T + F @ stats.szz @ F.T
            dF = si @ (stats.szy.T - F @ stats.szz)
            dS = 0.5 * si @ (E - stats.n * sigma) @ si
            g = np.array([np.sum(dF * Fk) + np.sum(dS * Sk) for Fk, Sk in zip(self.F, self.sigma)])
            return fun(w), -g * scale

        return _slsqp(fun_grad, start)
