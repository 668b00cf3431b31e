"""The batched solver: E instances of problem B.5 in one call (kernel.py's interior-point
method), statuses classified as the Clarabel reference classifies them.

Classification. The kernel solves the elastic problem (state bounds softened at cost
`penalty` per unit of violation, jerk limits hard), which always has a solution; its largest
slack is the least violation of the state bounds that any plan must make, up to the exact-
penalty condition (kernel.py). So an instance is
  - OPTIMAL     where the kernel converged and the largest slack is <= violation_tol;
  - INFEASIBLE  where it converged with a larger slack: no plan meets the bounds;
  - FAILED      where it did not converge in max_iter iterations (or met a nan).
Before the kernel, a sound check sets aside instances that are infeasible for a reason one
can read off the bounds (`surely_infeasible`): bounds that cross (lo_k > hi_k), or a bound
beyond the positions the acceleration limits allow at all. It never calls a feasible instance
infeasible; it does not find every infeasible one (the kernel classifies the rest), since it
looks at each step alone: stopping before one bound after passing another may be out of
reach although each is within reach on its own.
Where it errs: a feasible instance whose hard-problem multipliers exceed `penalty` (one a
hair's breadth from infeasible, e.g. braking at exactly a_min to stop at the bound) comes out
INFEASIBLE, and an infeasible one that needs less than violation_tol of violation comes out
OPTIMAL; Clarabel's own tolerances (1e-8) blur the same boundary.
"""

from __future__ import annotations

import numpy as np

from .kernel import solve_lanes
from .params import BIG, MPCParams
from .problem import _per_step
from .solution import FAILED, INFEASIBLE, OPTIMAL, MPCPlan, fallback_plan, plan_cost


def reach(x0: np.ndarray, prm: MPCParams) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) position at x_1..x_N, (E, N), of the relaxation that keeps only the
    acceleration limits: p_k grows with every a_i (all coefficients of B.5c are >= 0), so
    a = a_min (a_max) from x_1 on, one jerk step away, is its pointwise minimum (maximum).
    The velocity and jerk limits only shrink the set, so no plan leaves [lowest, highest]."""
    h = prm.dt
    p0, v0, a0 = x0[:, :1], x0[:, 1:2], x0[:, 2:]
    since_1 = (np.arange(prm.horizon) * h)[None, :]  # time since x_1
    out = []
    for a_lim in (prm.a_min, prm.a_max):
        j0 = (a_lim - a0) / h  # one jerk step to a_lim, then a constant acceleration
        p1 = p0 + h * v0 + h * h / 2 * a0 + h**3 / 6 * j0
        v1 = v0 + h * a0 + h * h / 2 * j0
        out.append(p1 + v1 * since_1 + a_lim / 2 * since_1**2)
    return out[0], out[1]


def surely_infeasible(x0, p_lo, p_hi, prm: MPCParams) -> tuple[np.ndarray, np.ndarray]:
    """Instances no plan can meet (crossed bounds, or a bound out of `reach`), (E,) bool, and
    a least violation each must make (m, 0 where not flagged): half a crossing gap (one of
    the two bounds gives at least that much), or how far a bound lies out of reach."""
    low, high = reach(x0, prm)
    gap = np.max(np.maximum(p_lo - p_hi, 0.0) / 2.0, axis=1, initial=0.0)
    out = np.max(np.maximum(p_lo - high, low - p_hi), axis=1, initial=0.0)
    least = np.maximum(gap, out)
    return least > 1e-9, np.where(least > 1e-9, least, 0.0)


def solve_batched(
    x0: np.ndarray,
    v_ref: np.ndarray | float,
    p_lo: np.ndarray,
    p_hi: np.ndarray,
    prm: MPCParams,
    precheck: bool = True,
) -> MPCPlan:
    """Plans of E instances: x0 (E, 3) = (p, v, a) now; v_ref scalar, (E,) or (E, N) for
    x_1..x_N; p_lo, p_hi (E, N) position bounds of x_1..x_N (+-inf for none; bounds.py).
    Never raises on the solver's account; INFEASIBLE / FAILED instances get the fallback.
    precheck=False sends every instance through the kernel (its own classification)."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    E, n = x0.shape[0], prm.horizon
    p_lo = np.broadcast_to(np.asarray(p_lo, dtype=np.float64), (E, n))
    p_hi = np.broadcast_to(np.asarray(p_hi, dtype=np.float64), (E, n))
    vr = _per_step(v_ref, E, n)
    sure, least = surely_infeasible(x0, np.clip(p_lo, -BIG, BIG), np.clip(p_hi, -BIG, BIG), prm)
    if not precheck:
        sure[:] = False
    run = np.flatnonzero(~sure)
    X, U, viol, iters, done = _kernel(x0[run], vr[run], p_lo[run], p_hi[run], prm)
    status = np.full(E, INFEASIBLE, dtype=np.int8)
    finite = np.isfinite(X).all(axis=(0, 1)) & np.isfinite(U).all(axis=0)
    st = np.where(viol <= prm.violation_tol, OPTIMAL, INFEASIBLE).astype(np.int8)
    st[(done < 1.0) | ~finite] = FAILED
    status[run] = st
    violation = least.copy()
    violation[run] = np.where(finite, viol, np.nan)
    iterations = np.zeros(E, dtype=np.int64)
    iterations[run] = iters
    p, v, a = (np.empty((E, n + 1)) for _ in range(3))
    j = np.empty((E, n))
    bad = status != OPTIMAL
    if bad.any():  # the fallback only where it is needed (a loop over the horizon)
        p[bad], v[bad], a[bad], j[bad] = fallback_plan(x0[bad], prm)
    p[:, 0], v[:, 0], a[:, 0] = x0[:, 0], x0[:, 1], x0[:, 2]
    ok = st == OPTIMAL
    rows = run[ok]
    p[rows, 1:], v[rows, 1:], a[rows, 1:] = X[0].T[ok], X[1].T[ok], X[2].T[ok]
    j[rows] = U.T[ok]
    cost = np.full(E, np.nan)
    cost[rows] = plan_cost(p[rows], v[rows], a[rows], j[rows], vr[rows], prm)
    return MPCPlan(status, p, v, a, j, cost, violation, iterations)


def _kernel(x0, vr, p_lo, p_hi, prm: MPCParams):
    """kernel.solve_lanes on E instances; (X (3, N, E), U (N, E), slack, iterations, done)."""
    E, n = x0.shape[0], prm.horizon
    ref = np.zeros((3, n, E))
    ref[0] = (x0[:, :1] + prm.times * vr).T  # p_ref_k = p_0 + t_k v_ref_k (§4.1)
    ref[1] = vr.T
    lim = prm.limits()
    bnd = np.empty((6, n, E))
    bnd[0] = np.clip(p_lo, -BIG, BIG).T
    bnd[1] = np.clip(p_hi, -BIG, BIG).T
    bnd[2], bnd[3] = lim["v_min"], lim["v_max"]
    bnd[4], bnd[5] = lim["a_min"], lim["a_max"]
    X = np.zeros((3, n, E))
    U = np.zeros((n, E))
    viol = np.zeros(E)
    iters = np.zeros(E)
    done = np.zeros(E)
    if E:
        solve_lanes(
            np.ascontiguousarray(x0.T),
            ref,
            np.ascontiguousarray(prm.stage_weights),
            float(prm.r_j),
            bnd,
            lim["j_min"],
            lim["j_max"],
            float(prm.dt),
            BIG,
            float(prm.penalty),
            float(prm.tol),
            int(prm.max_iter),
            X,
            U,
            viol,
            iters,
            done,
        )
    return X, U, viol, iters.astype(np.int64), done
