"""Problem B.5 modelled once in cvxpy with Parameters, solved by Clarabel: the reference.

`MPCProblem(prm)` builds the problem a single time; `solve_one` puts an instance's initial
state, reference and position bounds into its Parameters and re-solves. The problem is DPP
(`problem.is_dcp(dpp=True)`), so cvxpy compiles it on the first solve and afterwards only
maps the new Parameter values into Clarabel's data (tests/control/test_mpc_problem.py checks
that the compiled program is kept). `solve_reference` runs it over a batch, one instance at a
time. No solver outcome raises: INFEASIBLE and FAILED come back as statuses with the fallback
plan (solution.py).
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .params import BIG, MPCParams
from .solution import FAILED, INFEASIBLE, OPTIMAL, MPCPlan, fallback_plan

#: what the Parameter problem takes for "no bound": Clarabel reads a bound of 1e20 or more as
#: infinite and its presolve drops the row (cvxpy passes it through; an inf Parameter makes
#: Clarabel fail). Against +-BIG rows kept in the KKT system: ~40 % fewer rows on Paper B's
#: scenes, the same statuses and optima to the solver's tolerance (bench/bench_mpc.py)
CLARABEL_INF = 1e20

_STATUS = {
    cp.OPTIMAL: OPTIMAL,
    cp.OPTIMAL_INACCURATE: OPTIMAL,
    cp.INFEASIBLE: INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: INFEASIBLE,
}


class MPCProblem:
    """B.5 with Parameters x0 (3,), v_ref (N,), p_lo / p_hi (N,) (the position bounds of
    x_1..x_N from bounds.py), and the scalar limits a_min .. j_max (+-CLARABEL_INF for none).

    One flat variable z = [x_1, .., x_N, u_0, .., u_{N-1}] (states interleaved p, v, a) with
    a diagonal quadratic form: written this way cvxpy hands Clarabel the 4N variables and no
    auxiliary ones (sum_squares of an expression would add N per term)."""

    def __init__(self, prm: MPCParams) -> None:
        self.prm = prm
        n = prm.horizon
        self.x0 = cp.Parameter(3, name="x0")
        self.v_ref = cp.Parameter(n, name="v_ref")
        self.p_lo = cp.Parameter(n, name="p_lo")
        self.p_hi = cp.Parameter(n, name="p_hi")
        self.lim = {k: cp.Parameter(name=k) for k in prm.limits()}
        self.z = cp.Variable(4 * n, name="z")
        z, lim = self.z, self.lim
        sel = sp.eye(4 * n, format="csr")
        S_p, S_v, S_a = sel[0 : 3 * n : 3], sel[1 : 3 * n : 3], sel[2 : 3 * n : 3]
        S_u = sel[3 * n :]
        w = prm.stage_weights
        # B.5a with S = 0 and the references of §4.1 (v_ref, a = j = 0, p_ref_k = p_0 +
        # t_k v_ref_k): sum w (x - r)^2 = z' H z + q' z + const
        H = sp.diags(np.concatenate([w.T.reshape(-1), np.full(n, prm.r_j)]))
        q = S_v.T @ cp.multiply(-2.0 * w[1], self.v_ref)
        if prm.q_p > 0:
            p_ref = self.x0[0] + cp.multiply(prm.times, self.v_ref)
            q = q + S_p.T @ cp.multiply(-2.0 * w[0], p_ref)
        objective = cp.quad_form(z, H) + q @ z
        # B.5b-c: x_{k+1} - A x_k - B u_k = 0, x_0 = the Parameter
        A, B = prm.A, prm.B
        shift = sp.eye(n, k=-1)
        dyn = sp.hstack([sp.eye(3 * n) - sp.kron(shift, A), -sp.kron(sp.eye(n), B[:, None])])
        first = np.zeros((3 * n, 3))
        first[:3] = A
        constraints = [
            dyn @ z == first @ self.x0,
            S_p @ z >= self.p_lo,  # B.5d: the action's bounds (B.6, B.7, following)
            S_p @ z <= self.p_hi,
            S_v @ z >= lim["v_min"],  # B.5d: physical limits
            S_v @ z <= lim["v_max"],
            S_a @ z >= lim["a_min"],
            S_a @ z <= lim["a_max"],
            S_u @ z >= lim["j_min"],
            S_u @ z <= lim["j_max"],
        ]
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        for name, value in prm.limits().items():
            self.lim[name].value = float(_no_bound_infinite(np.array(value)))

    @property
    def x(self) -> np.ndarray | None:
        """The solution's states x_0 .. x_N as (3, N + 1), or None before a solve."""
        if self.z.value is None:
            return None
        n = self.prm.horizon
        return np.concatenate([self.x0.value[:, None], self.z.value[: 3 * n].reshape(n, 3).T], 1)

    @property
    def u(self) -> np.ndarray | None:
        return None if self.z.value is None else self.z.value[3 * self.prm.horizon :]

    def constant_cost(self) -> float:
        """The objective's constant sum w r^2 that cvxpy does not see (z' H z + q' z omits it)."""
        prm = self.prm
        w = prm.stage_weights
        c = float(np.sum(w[1] * self.v_ref.value**2))
        if prm.q_p > 0:
            c += float(np.sum(w[0] * (self.x0.value[0] + prm.times * self.v_ref.value) ** 2))
        return c

    def set(self, x0: np.ndarray, v_ref: np.ndarray, p_lo: np.ndarray, p_hi: np.ndarray) -> None:
        """One instance's values: x0 (3,), v_ref scalar or (N,), bounds (N,) with +-inf for none."""
        n = self.prm.horizon
        self.x0.value = np.asarray(x0, dtype=np.float64)
        self.v_ref.value = np.broadcast_to(np.asarray(v_ref, dtype=np.float64), (n,)).copy()
        self.p_lo.value = _no_bound_infinite(np.asarray(p_lo, dtype=np.float64))
        self.p_hi.value = _no_bound_infinite(np.asarray(p_hi, dtype=np.float64))

    def solve_one(
        self, x0: np.ndarray, v_ref: np.ndarray, p_lo: np.ndarray, p_hi: np.ndarray, **options
    ) -> tuple[int, np.ndarray | None, np.ndarray | None, float]:
        """Re-solve with Clarabel. Returns (status, x (3, N + 1) or None, u (N,) or None,
        cost). Never raises on the solver's account: a SolverError is FAILED."""
        self.set(x0, v_ref, p_lo, p_hi)
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                self.problem.solve(solver=cp.CLARABEL, **options)
        except (cp.error.SolverError, ArithmeticError, ValueError):
            return FAILED, None, None, float("nan")
        status = _STATUS.get(self.problem.status, FAILED)
        if status != OPTIMAL or self.z.value is None:
            return (status if status != OPTIMAL else FAILED), None, None, float("nan")
        cost = float(self.problem.value) + self.constant_cost()
        return OPTIMAL, self.x, np.array(self.u), cost


def solve_reference(
    x0: np.ndarray,
    v_ref: np.ndarray | float,
    p_lo: np.ndarray,
    p_hi: np.ndarray,
    prm: MPCParams,
    problem: MPCProblem | None = None,
    **options,
) -> MPCPlan:
    """Clarabel through cvxpy, one instance at a time: x0 (E, 3), v_ref scalar, (E,) or
    (E, N), bounds (E, N). The plan of an INFEASIBLE / FAILED instance is the fallback."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    E, n = x0.shape[0], prm.horizon
    v_ref = _per_step(v_ref, E, n)
    problem = problem or MPCProblem(prm)
    p, v, a, j = fallback_plan(x0, prm)
    status = np.empty(E, dtype=np.int8)
    cost = np.full(E, np.nan)
    iterations = np.zeros(E, dtype=np.int64)
    for e in range(E):  # the reference: one Clarabel solve per instance
        st, x, u, c = problem.solve_one(x0[e], v_ref[e], p_lo[e], p_hi[e], **options)
        status[e] = st
        stats = problem.problem.solver_stats
        iterations[e] = getattr(stats, "num_iters", 0) or 0
        if st == OPTIMAL:
            p[e], v[e], a[e], j[e], cost[e] = x[0], x[1], x[2], u, c
    return MPCPlan(status, p, v, a, j, cost, np.full(E, np.nan), iterations)


def _no_bound_infinite(bound: np.ndarray) -> np.ndarray:
    """A bound with "none" (|b| >= BIG, inf included) as +-CLARABEL_INF, the rest as it is."""
    return np.where(np.abs(bound) >= BIG, np.sign(bound) * CLARABEL_INF, bound)


def _per_step(v_ref, E: int, n: int) -> np.ndarray:
    """v_ref as (E, N): a scalar, per environment (E,), or per environment and step (E, N)."""
    r = np.asarray(v_ref, dtype=np.float64)
    if r.ndim == 1:
        r = r[:, None]
    return np.broadcast_to(r, (E, n))
