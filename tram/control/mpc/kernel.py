"""The batched solver's numba kernel: a primal-dual interior-point method (Mehrotra's
predictor-corrector) for E instances of the elastic form of problem B.5 at once.

Why this algorithm. All E problems share the dynamics and the cost; only x_0, the reference
and the bounds differ. An interior-point method on the stage-wise (unreduced) problem solves
each Newton system with one Riccati recursion along the horizon (3 states, 1 input), O(N) per
instance, and converges in 10-25 iterations to the accuracy of Clarabel, where a first-order
method with one shared factorisation (ADMM) needs hundreds to get there on a triple integrator.
The instances run side by side in LANES lanes: every loop over the lanes is innermost, so
LLVM may vectorise it, and a lane whose instance has converged takes the next one.

Elastic form. Every state bound sg (y - b) <= 0 (sg = -1 lower, +1 upper) gets a slack
variable s >= 0 at cost `penalty` s: sg (y - b) <= s. This problem always has a solution (the
jerk bounds, kept hard, are a box), and it equals the hard problem's wherever each multiplier
of the hard problem is below the penalty (exact penalty). The caller reads infeasibility off
the slack: the largest s of the optimum, the least violation any plan must make.

Layout: arrays (..., N, E) with the environment last; a state x_{k+1} is index k (x_0 is
fixed and no variable). Bound b = 2 c + side of state component c (0 p, 1 v, 2 a), side 0
lower, 1 upper; |bound| >= BIG is no bound (masked).
"""

from __future__ import annotations

import numba
import numpy as np

#: lanes: instances solved side by side; a lane whose instance has converged takes the next
#: one, so a batch costs its instances' mean iteration count, not the slowest one's
LANES = 8
#: no fast-math "nnan"/"ninf": the step-length ratios use +inf for "no limit"
_JIT = dict(cache=True, error_model="numpy", fastmath={"nsz", "arcp", "contract", "reassoc"})
_TINY = 1e-300


@numba.njit(**_JIT)
def _load(i, e, x0, ref, bnd, big, penalty, h, x, u, rf, bl, mk, cnt, s, w1, l1, l2, wj, lj):
    """Lane i takes instance e (e < 0: idle, no bounds): its data, the zero-jerk rollout,
    slacks and duals (1, and penalty - 1 on s >= 0 so that the s-row starts at 0)."""
    n = u.shape[0]
    h2 = h * h / 2.0
    ee = max(e, 0)
    p, v, a = x0[0, ee], x0[1, ee], x0[2, ee]
    for k in range(n):
        p, v = p + h * v + h2 * a, v + h * a
        u[k, i] = 0.0
        x[0, k, i], x[1, k, i], x[2, k, i] = p, v, a
        for c in range(3):
            rf[c, k, i] = ref[c, k, ee]
        for b in range(6):
            bv = bnd[b, k, ee]
            m = 1.0 if abs(bv) < big and e >= 0 else 0.0
            sg = 1.0 if b % 2 == 1 else -1.0
            over = sg * (x[b // 2, k, i] - bv) * m
            cnt[b, k] += int(m) - int(mk[b, k, i])
            bl[b, k, i] = bv * m
            mk[b, k, i] = m
            s[b, k, i] = max(over, 0.0) + 1.0
            w1[b, k, i] = s[b, k, i] - over
            l1[b, k, i] = 1.0
            l2[b, k, i] = penalty - 1.0
        for side in range(2):
            wj[side, k, i] = 1.0
            lj[side, k, i] = 1.0


@numba.njit(**_JIT)
def solve_lanes(
    x0,  # (3, E) initial states
    ref,  # (3, N, E) state references of x_1..x_N
    wgt,  # (3, N) stage weights (Q, terminal P on the last)
    r_j,  # scalar R
    bnd,  # (6, N, E) state bounds (p lo, p hi, v lo, v hi, a lo, a hi), +-BIG for none
    j_lo,  # scalar jerk bounds (+-BIG for none; hard)
    j_hi,
    h,  # dt
    big,
    penalty,
    tol,
    max_iter,
    X,  # out (3, N, E) states x_1..x_N
    U,  # out (N, E) jerks
    viol,  # out (E,) largest slack of the optimum
    iters,  # out (E,) iterations
    done_out,  # out (E,) 1 converged
):
    n = wgt.shape[1]
    E = x0.shape[1]
    L = LANES
    h2 = h * h / 2.0
    b0, b1, b2 = h * h * h / 6.0, h2, h
    has_j = (j_lo > -big, j_hi < big)
    bj = (j_lo, j_hi)
    n_j = (1.0 if has_j[0] else 0.0) + (1.0 if has_j[1] else 0.0)
    f3 = lambda: np.zeros((3, n, L))
    f6 = lambda: np.zeros((6, n, L))
    f2 = lambda: np.zeros((2, n, L))
    f1 = lambda: np.zeros((n, L))
    rf, x, dx, rdx, qd, hx, kx = f3(), f3(), f3(), f3(), f3(), f3(), f3()
    bl, mk, s, w1, l1, l2, rp, rs = f6(), f6(), f6(), f6(), f6(), f6(), f6(), f6()
    ds, dw1, dl1, dl2, c1, c2 = f6(), f6(), f6(), f6(), f6(), f6()
    d1a, d2a, iS = f6(), f6(), f6()  # l1 / w1, l2 / s, 1 / (d1 + d2): once per iteration
    wj, lj, rpj, dwj, dlj, cj = f2(), f2(), f2(), f2(), f2(), f2()
    u, du, rdu, qu, hu, gg, kff = f1(), f1(), f1(), f1(), f1(), f1(), f1()
    cnt = np.zeros((6, n), dtype=np.int64)  # lanes with bound b at step k; 0 skips it
    P = np.zeros((6, L))
    pv = np.zeros((3, L))
    tmp = np.zeros((3, L))
    mu, sig, alpha, m_cnt = np.zeros(L), np.zeros(L), np.zeros(L), np.zeros(L)
    active, err, gmax, nit = np.zeros(L), np.zeros(L), np.zeros(L), np.zeros(L)
    cmax, lmax = np.zeros(L), np.zeros(L)
    lane_env = np.full(L, -1)
    fresh = np.zeros(L)  # loaded after this iteration's residuals: no step yet
    nxt = 0
    for i in range(L):
        e = nxt if nxt < E else -1
        _load(i, e, x0, ref, bnd, big, penalty, h, x, u, rf, bl, mk, cnt, s, w1, l1, l2, wj, lj)
        lane_env[i] = e
        nxt += 1 if e >= 0 else 0
    while True:
        # --- residuals, mu, the Newton system's Hessian -----------------------------------
        for i in range(L):
            mu[i] = 0.0
            err[i] = 0.0
            cmax[i] = 0.0
            lmax[i] = 0.0
            m_cnt[i] = n_j * n
        for k in range(n):
            for c in range(3):
                w2 = 2.0 * wgt[c, k]
                for i in range(L):
                    rdx[c, k, i] = w2 * (x[c, k, i] - rf[c, k, i])
                    hx[c, k, i] = w2
            for i in range(L):
                rdu[k, i] = 2.0 * r_j * u[k, i]
                hu[k, i] = 2.0 * r_j
            for b in range(6):
                if cnt[b, k] == 0:
                    continue
                c = b // 2
                sg = 1.0 if b % 2 == 1 else -1.0
                for i in range(L):
                    m = mk[b, k, i]
                    r = (sg * (x[c, k, i] - bl[b, k, i]) - s[b, k, i] + w1[b, k, i]) * m
                    rp[b, k, i] = r
                    q = (penalty - l1[b, k, i] - l2[b, k, i]) * m
                    rs[b, k, i] = q
                    rdx[c, k, i] += sg * l1[b, k, i] * m
                    d1 = l1[b, k, i] / w1[b, k, i]
                    d2 = l2[b, k, i] / s[b, k, i]
                    isum = 1.0 / (d1 + d2)
                    d1a[b, k, i] = d1
                    d2a[b, k, i] = d2
                    iS[b, k, i] = isum
                    hx[c, k, i] += m * d1 * d2 * isum
                    c_1 = l1[b, k, i] * w1[b, k, i]
                    c_2 = l2[b, k, i] * s[b, k, i]
                    mu[i] += m * (c_1 + c_2)
                    m_cnt[i] += 2.0 * m
                    err[i] = max(err[i], max(abs(r), abs(q) / penalty))
                    # complementarity per pair, relative to its multiplier: a multiplier at
                    # the penalty (1e7) times a slack known to 1e-14 m is no smaller than 1e-7
                    cmp = max(c_1 / (1.0 + l1[b, k, i]), c_2 / (1.0 + l2[b, k, i]))
                    cmax[i] = max(cmax[i], m * cmp)
                    lmax[i] = max(lmax[i], m * l1[b, k, i])
            for side in range(2):
                if not has_j[side]:
                    continue
                sg = 1.0 if side == 1 else -1.0
                for i in range(L):
                    r = sg * (u[k, i] - bj[side]) + wj[side, k, i]
                    rpj[side, k, i] = r
                    rdu[k, i] += sg * lj[side, k, i]
                    hu[k, i] += lj[side, k, i] / wj[side, k, i]
                    mu[i] += lj[side, k, i] * wj[side, k, i]
                    err[i] = max(err[i], abs(r))
                    cmax[i] = max(cmax[i], lj[side, k, i] * wj[side, k, i] / (1.0 + lj[side, k, i]))
                    lmax[i] = max(lmax[i], lj[side, k, i])
        # reduced gradient along the dynamics (a costate pass): the dual residual in u
        for i in range(L):
            pv[0, i] = rdx[0, n - 1, i]
            pv[1, i] = rdx[1, n - 1, i]
            pv[2, i] = rdx[2, n - 1, i]
            gmax[i] = 0.0
        for k in range(n - 1, -1, -1):
            km = 1 if k >= 1 else 0
            for i in range(L):
                g = rdu[k, i] + b0 * pv[0, i] + b1 * pv[1, i] + b2 * pv[2, i]
                gmax[i] = max(gmax[i], abs(g))
                l0, la, lb = pv[0, i], pv[1, i], pv[2, i]
                pv[0, i] = rdx[0, k - km, i] + l0
                pv[1, i] = rdx[1, k - km, i] + h * l0 + la
                pv[2, i] = rdx[2, k - km, i] + h2 * l0 + h * la + lb
        # --- lanes whose instance converged (or ran out of iterations) take the next ------
        busy = False
        for i in range(L):
            mu[i] = mu[i] / max(m_cnt[i], 1.0)
            e = lane_env[i]
            if e < 0:
                continue
            # complementarity per pair (see above), primal residuals, and the reduced
            # gradient against the largest multiplier it sums (its rounding floor)
            # (N dt lmax: the size of a costate summing multipliers up to lmax)
            converged = cmax[i] < tol and err[i] < 1e4 * tol
            converged = converged and gmax[i] < 1e3 * tol * (1.0 + n * h * lmax[i])
            if converged or nit[i] >= max_iter:
                v_max = 0.0
                for k in range(n):
                    U[k, e] = u[k, i]
                    for c in range(3):
                        X[c, k, e] = x[c, k, i]
                    for b in range(6):
                        v_max = max(v_max, mk[b, k, i] * s[b, k, i])
                viol[e] = v_max
                iters[e] = nit[i]
                done_out[e] = 1.0 if converged else 0.0
                nit[i] = 0.0
                e = nxt if nxt < E else -1
                _load(
                    i,
                    e,
                    x0,
                    ref,
                    bnd,
                    big,
                    penalty,
                    h,
                    x,
                    u,
                    rf,
                    bl,
                    mk,
                    cnt,
                    s,
                    w1,
                    l1,
                    l2,
                    wj,
                    lj,
                )
                lane_env[i] = e
                fresh[i] = 1.0
                nxt += 1 if e >= 0 else 0
            busy = busy or lane_env[i] >= 0
        if not busy:
            break
        for i in range(L):
            # a lane loaded just now has stale residuals: no step for it in this iteration,
            # the next one starts from its own residuals
            active[i] = 1.0 if lane_env[i] >= 0 and fresh[i] == 0.0 else 0.0
            nit[i] += active[i]
            fresh[i] = 0.0

        # --- Riccati factorisation of the Newton system (shared by both solves) -----------
        for i in range(L):
            P[0, i] = hx[0, n - 1, i]
            P[1, i] = 0.0
            P[2, i] = 0.0
            P[3, i] = hx[1, n - 1, i]
            P[4, i] = 0.0
            P[5, i] = hx[2, n - 1, i]
        for k in range(n - 1, -1, -1):
            km = 1.0 if k >= 1 else 0.0  # x_0 is fixed: no state cost at k = 0
            kp = k - 1 if k >= 1 else 0
            for i in range(L):
                p00, p01, p02 = P[0, i], P[1, i], P[2, i]
                p11, p12, p22 = P[3, i], P[4, i], P[5, i]
                bp0 = b0 * p00 + b1 * p01 + b2 * p02
                bp1 = b0 * p01 + b1 * p11 + b2 * p12
                bp2 = b0 * p02 + b1 * p12 + b2 * p22
                g = hu[k, i] + b0 * bp0 + b1 * bp1 + b2 * bp2
                ig = 1.0 / g
                k0 = bp0 * ig
                k1 = (h * bp0 + bp1) * ig
                k2 = (h2 * bp0 + h * bp1 + bp2) * ig
                kx[0, k, i] = k0
                kx[1, k, i] = k1
                kx[2, k, i] = k2
                gg[k, i] = ig
                pa01 = h * p00 + p01
                pa02 = h2 * p00 + h * p01 + p02
                pa11 = h * p01 + p11
                pa12 = h2 * p01 + h * p11 + p12
                pa22 = h2 * p02 + h * p12 + p22
                P[0, i] = hx[0, kp, i] * km + p00 - g * k0 * k0
                P[1, i] = pa01 - g * k0 * k1
                P[2, i] = pa02 - g * k0 * k2
                P[3, i] = hx[1, kp, i] * km + h * pa01 + pa11 - g * k1 * k1
                P[4, i] = h * pa02 + pa12 - g * k1 * k2
                P[5, i] = hx[2, kp, i] * km + h2 * pa02 + h * pa12 + pa22 - g * k2 * k2

        # --- predictor (affine, sigma = 0), then corrector --------------------------------
        for phase in range(2):
            ph = float(phase)
            # right-hand side: r_d plus the eliminated bounds' terms
            for k in range(n):
                for c in range(3):
                    for i in range(L):
                        qd[c, k, i] = rdx[c, k, i]
                for i in range(L):
                    qu[k, i] = rdu[k, i]
                for b in range(6):
                    if cnt[b, k] == 0:
                        continue
                    c = b // 2
                    sg = 1.0 if b % 2 == 1 else -1.0
                    for i in range(L):
                        m = mk[b, k, i]
                        smu = sig[i] * mu[i]
                        d1, d2 = d1a[b, k, i], d2a[b, k, i]
                        # xi1 = (l1 r_p - r_c1) / w1, xi2 = r_c2 / s with r_c the
                        # complementarity (plus the corrector's terms in phase 1)
                        xi1 = (
                            d1 * rp[b, k, i]
                            - l1[b, k, i]
                            - ph * (c1[b, k, i] - smu) * (d1 / l1[b, k, i])
                        )
                        xi2 = l2[b, k, i] + ph * (c2[b, k, i] - smu) * (d2 / l2[b, k, i])
                        dw1[b, k, i] = xi1  # kept for the recovery below
                        dl2[b, k, i] = xi2
                        ell = (d2 * xi1 + d1 * (xi2 + rs[b, k, i])) * iS[b, k, i]
                        qd[c, k, i] += m * sg * ell
                for side in range(2):
                    if not has_j[side]:
                        continue
                    sg = 1.0 if side == 1 else -1.0
                    for i in range(L):
                        rc = lj[side, k, i] * wj[side, k, i]
                        rc += ph * (cj[side, k, i] - sig[i] * mu[i])
                        xi = (lj[side, k, i] * rpj[side, k, i] - rc) / wj[side, k, i]
                        dlj[side, k, i] = xi
                        qu[k, i] += sg * xi
            # backward pass of the linear terms, then forward from dx_0 = 0
            for i in range(L):
                pv[0, i] = qd[0, n - 1, i]
                pv[1, i] = qd[1, n - 1, i]
                pv[2, i] = qd[2, n - 1, i]
            for k in range(n - 1, -1, -1):
                kp = k - 1 if k >= 1 else 0
                km = 1.0 if k >= 1 else 0.0
                for i in range(L):
                    q_u = qu[k, i] + b0 * pv[0, i] + b1 * pv[1, i] + b2 * pv[2, i]
                    kff[k, i] = q_u * gg[k, i]
                    l0, la, lb = pv[0, i], pv[1, i], pv[2, i]
                    pv[0, i] = km * qd[0, kp, i] + l0 - kx[0, k, i] * q_u
                    pv[1, i] = km * qd[1, kp, i] + h * l0 + la - kx[1, k, i] * q_u
                    pv[2, i] = km * qd[2, kp, i] + h2 * l0 + h * la + lb - kx[2, k, i] * q_u
            for i in range(L):
                tmp[0, i] = 0.0
                tmp[1, i] = 0.0
                tmp[2, i] = 0.0
                alpha[i] = 1.0  # here: the largest -direction / value (step = 1 / it)
            for k in range(n):
                for i in range(L):
                    d0, dv, da = tmp[0, i], tmp[1, i], tmp[2, i]
                    dd = -(kx[0, k, i] * d0 + kx[1, k, i] * dv + kx[2, k, i] * da + kff[k, i])
                    du[k, i] = dd
                    tmp[0, i] = d0 + h * dv + h2 * da + b0 * dd
                    tmp[1, i] = dv + h * da + b1 * dd
                    tmp[2, i] = da + b2 * dd
                    dx[0, k, i] = tmp[0, i]
                    dx[1, k, i] = tmp[1, i]
                    dx[2, k, i] = tmp[2, i]
                # recover the eliminated directions, and how far they may go
                for b in range(6):
                    if cnt[b, k] == 0:
                        continue
                    c = b // 2
                    sg = 1.0 if b % 2 == 1 else -1.0
                    for i in range(L):
                        m = mk[b, k, i]
                        d1, d2 = d1a[b, k, i], d2a[b, k, i]
                        xi1, xi2 = dw1[b, k, i], dl2[b, k, i]
                        dy = sg * dx[c, k, i]
                        dsv = m * (d1 * dy + xi1 - xi2 - rs[b, k, i]) * iS[b, k, i]
                        dl1v = m * (d1 * (dy - dsv) + xi1)
                        dw1v = m * (-rp[b, k, i] - dy + dsv)
                        dl2v = m * (-xi2 - d2 * dsv)
                        ds[b, k, i] = dsv
                        dl1[b, k, i] = dl1v
                        dw1[b, k, i] = dw1v
                        dl2[b, k, i] = dl2v
                        r1 = max(-dsv / s[b, k, i], -dl1v / l1[b, k, i])
                        r2 = max(-dw1v / w1[b, k, i], -dl2v / l2[b, k, i])
                        alpha[i] = max(alpha[i], max(r1, r2))
                for side in range(2):
                    if not has_j[side]:
                        continue
                    sg = 1.0 if side == 1 else -1.0
                    for i in range(L):
                        dd = sg * du[k, i]
                        dwv = -rpj[side, k, i] - dd
                        dlv = (lj[side, k, i] / wj[side, k, i]) * dd + dlj[side, k, i]
                        dwj[side, k, i] = dwv
                        dlj[side, k, i] = dlv
                        r = max(-dwv / wj[side, k, i], -dlv / lj[side, k, i])
                        alpha[i] = max(alpha[i], r)
            for i in range(L):
                alpha[i] = 1.0 / alpha[i]  # the largest step in (0, 1] that keeps all > 0
            if phase == 0:
                # mu after the affine step -> centring sigma = (mu_aff / mu)^3 (Mehrotra)
                for i in range(L):
                    sig[i] = 0.0
                for k in range(n):
                    for b in range(6):
                        if cnt[b, k] == 0:
                            continue
                        for i in range(L):
                            a = alpha[i]
                            m = mk[b, k, i]
                            sig[i] += m * (
                                (l1[b, k, i] + a * dl1[b, k, i]) * (w1[b, k, i] + a * dw1[b, k, i])
                                + (l2[b, k, i] + a * dl2[b, k, i]) * (s[b, k, i] + a * ds[b, k, i])
                            )
                            c1[b, k, i] = dl1[b, k, i] * dw1[b, k, i]
                            c2[b, k, i] = dl2[b, k, i] * ds[b, k, i]
                    for side in range(2):
                        if not has_j[side]:
                            continue
                        for i in range(L):
                            a = alpha[i]
                            sig[i] += (lj[side, k, i] + a * dlj[side, k, i]) * (
                                wj[side, k, i] + a * dwj[side, k, i]
                            )
                            cj[side, k, i] = dlj[side, k, i] * dwj[side, k, i]
                for i in range(L):
                    ratio = sig[i] / max(m_cnt[i], 1.0) / max(mu[i], _TINY)
                    sig[i] = min(ratio * ratio * ratio, 1.0)

        # --- the step: 0.99 of the way to the boundary, active lanes only -----------------
        for i in range(L):
            alpha[i] = min(1.0, 0.99 * alpha[i]) * active[i]
        for k in range(n):
            for i in range(L):
                a = alpha[i]
                u[k, i] += a * du[k, i]
                x[0, k, i] += a * dx[0, k, i]
                x[1, k, i] += a * dx[1, k, i]
                x[2, k, i] += a * dx[2, k, i]
            for b in range(6):
                if cnt[b, k] == 0:
                    continue
                for i in range(L):
                    a = alpha[i] * mk[b, k, i]
                    s[b, k, i] += a * ds[b, k, i]
                    w1[b, k, i] += a * dw1[b, k, i]
                    l1[b, k, i] += a * dl1[b, k, i]
                    l2[b, k, i] += a * dl2[b, k, i]
            for side in range(2):
                if not has_j[side]:
                    continue
                for i in range(L):
                    a = alpha[i]
                    wj[side, k, i] += a * dwj[side, k, i]
                    lj[side, k, i] += a * dlj[side, k, i]
