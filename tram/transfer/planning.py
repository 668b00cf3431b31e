"""MLEMTRL stage 2: model-based planning (thesis Paper E, Section 5.2).

- `value_iteration`: E.8, batched over M models as one array operation, discounted (gamma) or
  finite-horizon (H steps, undiscounted unless gamma is given too).
- `lqr_gain` / `riccati_iteration`: the infinite-horizon discrete LQR, minimising
  sum_t s'Qs + a'Ra under s' = A s + B a, by scipy's discrete ARE or by iterating the Riccati
  recursion; the policy is a = -K s with K = (R + B'PB)^-1 B'PA.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_discrete_are


class ValueIterationResult(NamedTuple):
    values: np.ndarray  # (M, S)
    policy: np.ndarray  # (M, S) greedy actions (for a horizon: the first step's)
    iterations: int


def value_iteration(
    P,
    R,
    gamma: float | None = None,
    horizon: int | None = None,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> ValueIterationResult:
    """Optimal values and greedy policies of M tabular models at once.

    P (M, S, A, S) transition probabilities, R (M, S, A) or anything broadcasting to it (e.g.
    (S, A): the thesis's shared reward). Q = R + gamma * sum_s' P V; V = max_a Q.
    Discounted (gamma in [0, 1), no horizon): iterate until the sup-norm change is below tol.
    Horizon H: exactly H backups from V = 0 (gamma defaults to 1), the policy of the first step.
    Ties go to the lowest action index.
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 4 or P.shape[1] != P.shape[3]:
        raise ValueError(f"P must be (M, S, A, S), got shape {P.shape}")
    m, s, a, _ = P.shape
    R = np.broadcast_to(np.asarray(R, dtype=float), (m, s, a))
    if horizon is None:
        if gamma is None or not 0.0 <= gamma < 1.0:
            raise ValueError("give a discount gamma in [0, 1), or a horizon")
        steps = max_iter
    else:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        gamma = 1.0 if gamma is None else gamma
        steps = horizon
    V = np.zeros((m, s))
    Q = np.broadcast_to(R, (m, s, a))
    iterations = 0
    while iterations < steps:
        iterations += 1
        Q = R + gamma * np.einsum("msat,mt->msa", P, V)
        V_new = Q.max(axis=2)
        delta = float(np.max(np.abs(V_new - V))) if V.size else 0.0
        V = V_new
        if horizon is None and delta < tol:
            break
    if horizon is None:
        # the greedy policy of the converged values
        Q = R + gamma * np.einsum("msat,mt->msa", P, V)
    # with a horizon, the last Q computed is the first step's (H backups from V = 0)
    return ValueIterationResult(V, Q.argmax(axis=2), iterations)


def _gain(A, B, R, P) -> np.ndarray:
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def lqr_gain(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """(K, P): the stationary LQR gain (a = -K s) and cost-to-go matrix, by the discrete ARE."""
    A, B, Q, R = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, Q, R))
    if B.shape[0] != A.shape[0]:
        B = B.reshape(A.shape[0], -1)
    P = solve_discrete_are(A, B, Q, R)
    K = _gain(A, B, R, P)
    _check_stable(A, B, K)
    return K, P


def _check_stable(A, B, K) -> None:
    if not np.all(np.isfinite(K)) or np.max(np.abs(np.linalg.eigvals(A - B @ K))) >= 1.0:
        raise ValueError("no stabilising LQR gain: is (A, B) stabilisable?")


def riccati_iteration(
    A, B, Q, R, tol: float = 1e-12, max_iter: int = 100_000
) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) by iterating P <- Q + A'PA - A'PB (R + B'PB)^-1 B'PA from P = Q to convergence."""
    A, B, Q, R = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, Q, R))
    if B.shape[0] != A.shape[0]:
        B = B.reshape(A.shape[0], -1)
    P = Q.copy()
    for _ in range(max_iter):
        K = _gain(A, B, R, P)
        P_new = Q + A.T @ P @ (A - B @ K)
        P_new = 0.5 * (P_new + P_new.T)
        if not np.all(np.isfinite(P_new)):
            raise ValueError("the Riccati recursion diverged: is (A, B) stabilisable?")
        if np.max(np.abs(P_new - P)) <= tol * max(1.0, np.max(np.abs(P_new))):
            P = P_new
            break
        P = P_new
    else:
        raise ValueError("the Riccati recursion did not converge: is (A, B) stabilisable?")
    K = _gain(A, B, R, P)
    _check_stable(A, B, K)
    return K, P
