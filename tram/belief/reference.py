"""Straightforward per-particle Python implementation of Algorithms 3-4 (for tests and the bench).

Loops over environments, particles and cars exactly as Algorithm 4 is printed, with scalar
`math`. It consumes the same `StepNoise` as the vectorised filter, so on the same noise both
give the same particles and weights (up to floating-point summation order).
"""

from __future__ import annotations

import math

import numpy as np

from .params import FilterParams
from .particle_filter import BeliefState, StepNoise


def _gap_term(v, dv, d, k, prm: FilterParams):
    """Eq. D.9: -a_max (d*(v, dv) / d)^2 with d* = d0 + max(v T + v dv k, 0), k = 1 / (2 sqrt(a_max alpha_b))."""
    q = (prm.d0 + max(v * prm.T_gap + v * dv * k, 0.0)) / d
    return -prm.a_max * (q * q)


def _accel(i, p, v, yld, inv_vdes, k_ab, present, ego_cleared, prm: FilterParams):
    """Acceleration of car i of one particle (lists over cars)."""
    N = len(p)
    lead, best = -1, -math.inf
    for j in range(N):  # nearest present car ahead; among equal positions the higher slot
        if j == i or not present[j]:
            continue
        if p[j] < p[i] or (p[j] == p[i] and j < i):
            if p[j] >= best:
                best, lead = p[j], j
    r = v[i] * inv_vdes[i]
    a_free = prm.a_max * (1.0 - (r * r) * (r * r) if prm.delta == 4.0 else 1.0 - r**prm.delta)
    a_lead = 0.0
    if lead >= 0:
        a_lead = _gap_term(
            v[i], v[i] - v[lead], max(p[i] - p[lead] - prm.car_length, prm.gap_eps), k_ab[i], prm
        )
    a_stop = _gap_term(v[i], v[i], max(p[i], prm.gap_eps), k_ab[i], prm)
    a_yield = min(a_stop, a_lead) if lead >= 0 else a_stop
    yielding = yld[i] and not (prm.yield_release == "ego_cleared" and ego_cleared)
    a = a_yield if yielding else a_free + a_lead
    return max(a, -prm.b_max)


def update_reference(
    s: BeliefState, p_hat, v_hat, car_id, car_mask, ego_cleared, noise: StepNoise, prm: FilterParams
) -> BeliefState:
    """One Algorithm-4 update, one environment, particle and car at a time."""
    E, M, N = s.p.shape
    out = BeliefState.empty(E, M, N)
    k_new = 0
    dt = prm.dt_physics
    for e in range(E):
        present = [bool(s.ids[e, n] >= 0) for n in range(N)]
        # associate (Alg. 4 line 4: "if x_n is new"): old slot of each new slot's car
        src = [-1] * N
        for n in range(N):
            if car_mask[e, n]:
                for k in range(N):
                    if s.ids[e, k] >= 0 and s.ids[e, k] == car_id[e, n]:
                        src[n] = k
                        break
        P = np.zeros((M, N))
        V = np.zeros((M, N))
        Y = np.zeros((M, N), bool)
        VD = np.ones((M, N))
        AB = np.ones((M, N))
        logw = np.zeros(M)
        for m in range(M):
            p = [float(x) for x in s.p[e, m]]
            v = [float(x) for x in s.v[e, m]]
            yld = [bool(x) for x in s.yld[e, m]]
            inv = [float(x) for x in s.inv_vdes[e, m]]
            kab = [float(x) for x in s.k_ab[e, m]]
            for n in range(N):  # lines 7-8
                if present[n] and noise.flip_u[e, m, n] < prm.xi:
                    yld[n] = not yld[n]
            for _ in range(prm.n_substeps):  # lines 9-10, simulator substeps
                acc = [
                    _accel(n, p, v, yld, inv, kab, present, bool(s.ego_cleared[e]), prm)
                    + prm.sigma_a * float(noise.accel[e, m, n])
                    if present[n]
                    else 0.0
                    for n in range(N)
                ]
                for n in range(N):
                    if present[n]:
                        v1 = max(v[n] + acc[n] * dt, 0.0)
                        p[n] = p[n] - 0.5 * (v[n] + v1) * dt
                        v[n] = v1
            ll = 0.0
            for n in range(N):  # line 12, known cars in their new slot
                k = src[n]
                if k >= 0:
                    P[m, n], V[m, n], Y[m, n], VD[m, n], AB[m, n] = (
                        p[k],
                        v[k],
                        yld[k],
                        inv[k],
                        kab[k],
                    )
                    zp = (p[k] - p_hat[e, n]) / prm.sigma_p
                    zv = (v[k] - v_hat[e, n]) / prm.sigma_v
                    ll += -0.5 * (zp * zp + zv * zv)
            logw[m] = ll + (s.logw[e, m] if prm.carry_weights else 0.0)  # line 14 (log)
        mx = max(logw)  # lines 16-18
        w = [math.exp(x - mx) for x in logw]
        tot = sum(w)
        logw = [x - (mx + math.log(tot)) for x in logw]
        w = [x / tot for x in w]
        ess = 1.0 / sum(x * x for x in w)
        new = [bool(car_mask[e, n]) and src[n] < 0 for n in range(N)]
        need = ess < prm.resample_threshold or (prm.resample_on_new_car and any(new))
        if need:  # lines 19-21, systematic
            cum, c = [], 0.0
            for x in w:
                c += x
                cum.append(c)
            cum[-1] = 1.0
            idx, i = [], 0
            for k in range(M):
                u = (float(noise.resample_u[e]) + k) / M
                while i < M - 1 and cum[i] <= u:
                    i += 1
                idx.append(i)
            P, V, Y, VD, AB = P[idx], V[idx], Y[idx], VD[idx], AB[idx]
            logw = [-math.log(M)] * M
        for n in range(N):  # Algorithm 3
            if new[n]:
                z = noise.init[k_new]
                k_new += 1
                order = sorted(range(M), key=lambda m: z[m, 4])  # particle of rank r: order[r]
                rank = [0] * M
                for r, m in enumerate(order):
                    rank[m] = r
                for m in range(M):
                    P[m, n] = p_hat[e, n] + prm.sigma_p * z[m, 0]
                    V[m, n] = max(v_hat[e, n] + prm.sigma_v * z[m, 1], 0.0)
                    Y[m, n] = rank[m] >= prm.n_take_way  # the prior's share yields (Alg. 3)
                    if prm.car_params == "sampled":
                        vd = prm.v_desired_min + (prm.v_desired_max - prm.v_desired_min) * z[m, 2]
                        ab = prm.alpha_b_min + (prm.alpha_b_max - prm.alpha_b_min) * z[m, 3]
                    else:
                        vd, ab = prm.v_desired_nominal, prm.alpha_b_nominal
                    VD[m, n] = 1.0 / vd
                    AB[m, n] = 1.0 / (2.0 * math.sqrt(prm.a_max * ab))
        for n in range(N):
            if src[n] >= 0:
                out.ids[e, n], out.age[e, n] = car_id[e, n], s.age[e, src[n]] + 1
            elif new[n]:
                out.ids[e, n], out.age[e, n] = car_id[e, n], 0
        out.p[e], out.v[e], out.yld[e], out.inv_vdes[e], out.k_ab[e] = P, V, Y, VD, AB
        out.logw[e] = logw
        out.ess[e] = ess
        out.resampled[e] = need
        out.ego_cleared[e] = bool(ego_cleared[e])
    return out
