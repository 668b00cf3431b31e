"""Optional numba kernel of one particle-filter update (same semantics as `update_numpy`).

One compiled, single-threaded loop over environments. Each environment's particles are copied
into car-major (N, M) buffers so that the prediction substeps run over the particle axis
without branches (selects only) and LLVM can vectorise them. The floating-point operations are
those of the numpy path and reference.py, consuming the same `StepNoise`; results agree to
rounding. Importing this module raises ImportError without numba; the filter then uses numpy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tram.sim import rng

from . import streams
from .params import FilterParams
from .state import BeliefState, StepNoise, noise_pairs

# (selects `a if a > b else b` stand for max() throughout: numba's min/max builtins do not vectorise)
_JIT = {"cache": True, "error_model": "numpy", "fastmath": True}
# the noise kernel is compiled without fastmath: its bits must follow tram/sim/rng.py exactly
_JIT_RNG = {"cache": True, "error_model": "numpy"}

_U30, _U27, _U31, _U32, _U11, _U56 = (np.uint64(x) for x in (30, 27, 31, 32, 11, 56))
_UM1, _UM2, _UGOLD, _ULOW = (
    np.uint64(rng.M1),
    np.uint64(rng.M2),
    np.uint64(rng.GOLDEN),
    np.uint64(0xFFFFFFFF),
)
_TWO_M53, _TWO_M32 = 2.0**-53, 2.0**-32


@numba.njit(**_JIT_RNG)
def _bits(key, tag, a, b):
    """rng.bits for one coordinate (uint64 wrap-around arithmetic)."""
    w = (np.uint64(tag) << _U56) | (np.uint64(a) << _U32) | np.uint64(b)
    z = key + w * _UGOLD
    z = (z ^ (z >> _U30)) * _UM1
    z = (z ^ (z >> _U27)) * _UM2
    return z ^ (z >> _U31)


@numba.njit(**_JIT_RNG)
def _uniform(key, tag, a, b):
    return np.float64(_bits(key, tag, a, b) >> _U11) * _TWO_M53


_A, _B, _C, _D = rng.AS241_A, rng.AS241_B, rng.AS241_C, rng.AS241_D


@numba.njit(**_JIT_RNG)
def _icdf(u):
    """rng.normal_icdf_scalar: AS241 in the same operation order (Horner, highest power first)."""
    q = u - 0.5
    if abs(q) <= 0.425:
        r = 0.180625 - q * q
        num = (
            (((((_A[0] * r + _A[1]) * r + _A[2]) * r + _A[3]) * r + _A[4]) * r + _A[5]) * r + _A[6]
        ) * r + _A[7]
        den = (
            (((((_B[0] * r + _B[1]) * r + _B[2]) * r + _B[3]) * r + _B[4]) * r + _B[5]) * r + _B[6]
        ) * r + _B[7]
        return q * num / den
    r = math.sqrt(-math.log(u if q <= 0.0 else 1.0 - u)) - 1.6
    num = (
        (((((_C[0] * r + _C[1]) * r + _C[2]) * r + _C[3]) * r + _C[4]) * r + _C[5]) * r + _C[6]
    ) * r + _C[7]
    den = (
        (((((_D[0] * r + _D[1]) * r + _D[2]) * r + _D[3]) * r + _D[4]) * r + _D[5]) * r + _D[6]
    ) * r + _D[7]
    x = num / den
    return -x if q < 0.0 else x


@numba.njit(**_JIT_RNG)
def _icdf_many(u, z, tail):
    """z = _icdf(u) elementwise, bit for bit: the central branch for every element first (a
    select-free loop LLVM vectorises), then the tail branch for the ~15 % with |u - 1/2| > 0.425,
    gathered first without branches (`tail`: an int64 scratch of u's size) so that the random
    15 % cost no mispredicted jumps."""
    n = u.size
    for i in range(n):
        q = u[i] - 0.5
        r = 0.180625 - q * q
        num = (
            (((((_A[0] * r + _A[1]) * r + _A[2]) * r + _A[3]) * r + _A[4]) * r + _A[5]) * r + _A[6]
        ) * r + _A[7]
        den = (
            (((((_B[0] * r + _B[1]) * r + _B[2]) * r + _B[3]) * r + _B[4]) * r + _B[5]) * r + _B[6]
        ) * r + _B[7]
        z[i] = q * num / den
    k = 0
    for i in range(n):
        tail[k] = i
        k += abs(u[i] - 0.5) > 0.425
    for t in range(k):
        z[tail[t]] = _icdf(u[tail[t]])


@numba.njit(**_JIT_RNG)
def _draw_kernel(
    keys,
    steps,
    present,
    new,
    flip_u,
    accel,
    resample_u,
    init,
    t_flip,
    t_accel,
    t_res,
    t_pv,
    t_vd,
    t_ab,
    t_ord,
):
    E, M, N = flip_u.shape
    H = (N + 1) // 2
    L = M * H
    uf = np.empty(
        2 * L
    )  # flip uniforms, then the accel uniforms and normals, index 2 (m H + j) + half
    ua = np.empty(2 * L)
    za = np.empty(2 * L)
    tail = np.empty(2 * L, np.int64)
    upv = np.empty(2 * M)  # a new car's (z_p, z_v) uniforms and normals, index 2 m + (0 | 1)
    zpv = np.empty(2 * M)
    k_new = 0
    for e in range(E):
        key = keys[e]
        a = steps[e]
        for i in range(L):
            h = _bits(key, t_flip, a, i)
            g = _bits(key, t_accel, a, i)
            uf[2 * i] = np.float64(h >> _U32) * _TWO_M32
            uf[2 * i + 1] = np.float64(h & _ULOW) * _TWO_M32
            ua[2 * i] = (np.float64(g >> _U32) + 0.5) * _TWO_M32
            ua[2 * i + 1] = (np.float64(g & _ULOW) + 0.5) * _TWO_M32
        _icdf_many(ua, za, tail)
        for m in range(M):
            for n in range(N):
                if present[e, n]:
                    flip_u[e, m, n] = np.float32(uf[2 * H * m + n])
                    accel[e, m, n] = np.float32(za[2 * H * m + n])
                else:
                    flip_u[e, m, n] = 0.0
                    accel[e, m, n] = 0.0
        resample_u[e] = _uniform(key, t_res, a, 0)
        for n in range(N):
            if not new[e, n]:
                continue
            for m in range(M):
                g = _bits(key, t_pv, a, m * N + n)
                upv[2 * m] = (np.float64(g >> _U32) + 0.5) * _TWO_M32
                upv[2 * m + 1] = (np.float64(g & _ULOW) + 0.5) * _TWO_M32
            _icdf_many(upv, zpv, tail)
            for m in range(M):
                b = m * N + n
                init[k_new, m, 0] = zpv[2 * m]
                init[k_new, m, 1] = zpv[2 * m + 1]
                init[k_new, m, 2] = _uniform(key, t_vd, a, b)
                init[k_new, m, 3] = _uniform(key, t_ab, a, b)
                init[k_new, m, 4] = _uniform(key, t_ord, a, b)
            k_new += 1


def draw_noise_numba(
    keys: np.ndarray, steps: np.ndarray, present: np.ndarray, new: np.ndarray, n_particles: int
) -> StepNoise:
    """`particle_filter.draw_noise` compiled: the same numbers (bit for bit, except that the
    log of the normals' tail branch may round differently from numpy's)."""
    present = np.ascontiguousarray(present, bool)
    new = np.ascontiguousarray(new, bool)
    E, N = present.shape
    M = int(n_particles)
    assert noise_pairs(N) == (N + 1) // 2
    noise = StepNoise(
        flip_u=np.empty((E, M, N), np.float32),
        accel=np.empty((E, M, N), np.float32),
        resample_u=np.empty(E),
        init=np.empty((int(new.sum()), M, 5)),
    )
    _draw_kernel(
        np.ascontiguousarray(keys, np.uint64),
        np.ascontiguousarray(steps, np.int64),
        present,
        new,
        noise.flip_u,
        noise.accel,
        noise.resample_u,
        noise.init,
        streams.T_PF_FLIP,
        streams.T_PF_ACCEL,
        streams.T_PF_RESAMPLE,
        streams.T_PF_INIT_PV,
        streams.T_PF_INIT_VDES,
        streams.T_PF_INIT_AB,
        streams.T_PF_INIT_ORDER,
    )
    return noise


@numba.njit(**_JIT)
def _predict_env(
    P,
    V,
    Y,
    INV,
    K,
    NZ,
    present,
    released,
    n_sub,
    dt,
    a_max,
    delta,
    d0,
    T_gap,
    L,
    b_max,
    eps,
    best,
    blv,
    has,
    A,
):
    """Alg. 4 lines 9-10 for one environment, in place on car-major (N, M) buffers.

    Written with comparisons and selects only (numba's min/max builtins are not vectorised):
    `has` is 1.0 where the particle-car has a leader, `best` / `blv` its position / speed.
    """
    N, M = P.shape
    for _s in range(n_sub):
        for i in range(N):
            if not present[i]:
                continue
            for m in range(M):
                best[m] = -1e300
                blv[m] = 0.0
                has[m] = 0.0
            for j in range(N):  # leader: nearest present car ahead in the particle (ties: slot)
                if j == i or not present[j]:
                    continue
                tie = j < i
                for m in range(M):
                    pj = P[j, m]
                    pi = P[i, m]
                    take = ((pj < pi) | ((pj == pi) & tie)) & (pj >= best[m])
                    best[m] = pj if take else best[m]
                    blv[m] = V[j, m] if take else blv[m]
                    has[m] = 1.0 if take else has[m]
            yielding = not released
            for m in range(M):
                v = V[i, m]
                p = P[i, m]
                k = K[i, m]
                # D.9 with the leader (0 without one)
                gl = p - best[m] - L
                gl = gl if gl > eps else eps  # noqa: FURB136
                nl = v * T_gap + v * (v - blv[m]) * k
                nl = nl if nl > 0.0 else 0.0  # noqa: FURB136
                # D.9 against the stop line (d = p, v_leader = 0)
                gs = p if p > eps else eps  # noqa: FURB136
                ns = v * T_gap + v * v * k
                ns = ns if ns > 0.0 else 0.0  # noqa: FURB136
                # one division for both quotients (the loop's bottleneck); equal to rounding
                inv = 1.0 / (gl * gs)
                ql = (d0 + nl) * gs * inv
                a_lead = -a_max * (ql * ql) * has[m]
                qs = (d0 + ns) * gl * inv
                a_stop = -a_max * (qs * qs)
                # D.10 free road
                r = v * INV[i, m]
                r2 = r * r
                a_free = a_max * (1.0 - r2 * r2)  # delta = 4 (Table 2); other deltas use numpy
                a_yield = a_stop if (a_stop < a_lead or has[m] == 0.0) else a_lead
                a = a_yield if (Y[i, m] and yielding) else a_free + a_lead
                a = a if a > -b_max else -b_max  # noqa: FURB136
                A[i, m] = a + NZ[i, m]
        for i in range(N):
            if not present[i]:
                continue
            for m in range(M):
                v = V[i, m]
                v1 = v + A[i, m] * dt
                v1 = v1 if v1 > 0.0 else 0.0  # noqa: FURB136
                P[i, m] = P[i, m] - 0.5 * (v + v1) * dt
                V[i, m] = v1


_LOG2E, _LN2_HI, _LN2_LO = 1.4426950408889634, 0.6931471803691238, 1.9082149292705877e-10
_EXP_C = tuple(
    1.0 / math.factorial(i) for i in range(14)
)  # Taylor to r^13: < 1e-17 on |r| <= ln2/2


@numba.njit(**_JIT_RNG)
def _exp_many(x, out, bits):
    """out = exp(x) for x <= 0, in loops LLVM vectorises (math.exp is a scalar libm call):
    x = k ln2 + r (Cody-Waite, without fastmath), exp(r) by its Taylor series, 2^k from the
    exponent bits (`bits`: an int64 scratch of x's size). Within 2 ulp of exp; 0 below -708,
    where exp is under 1e-307 (a particle weight of nothing)."""
    n = x.size
    for i in range(n):
        xi = x[i] if x[i] > -708.0 else -708.0  # noqa: FURB136
        k = math.floor(xi * _LOG2E + 0.5)
        r = (xi - k * _LN2_HI) - k * _LN2_LO
        p = _EXP_C[13]
        for c in range(12, -1, -1):
            p = p * r + _EXP_C[c]
        out[i] = p if x[i] > -708.0 else 0.0
        bits[i] = np.int64(k + 1023.0) << 52
    scale = bits.view(np.float64)
    for i in range(n):
        out[i] = out[i] * scale[i]


@numba.njit(**_JIT)
def _kth_smallest(a, k):
    """The k-th smallest value of a (0-based; Hoare's selection, reorders a in place)."""
    lo, hi = 0, a.size - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@numba.njit(**_JIT)
def _upper_half(u, h, scratch, out):
    """out[m] = (rank of u[m] in a stable ascending sort) >= h, without sorting: the particles
    Algorithm 3 makes yield, the h lowest take way (same split as np.argsort(u, kind="stable"))."""
    M = u.size
    if h <= 0 or h >= M:
        for m in range(M):
            out[m] = h <= 0
        return
    for m in range(M):
        scratch[m] = u[m]
    t = _kth_smallest(scratch, h)
    r = 0  # ties with t take ranks in slot order, after every value below t
    for m in range(M):
        r += u[m] < t
    for m in range(M):
        if u[m] == t:
            out[m] = r >= h
            r += 1
        else:
            out[m] = u[m] > t


@numba.njit(**_JIT)
def _update_kernel(
    ids,
    age,
    p_in,
    v_in,
    y_in,
    inv_in,
    k_in,
    logw_in,
    ego_cleared_in,
    p_hat,
    v_hat,
    car_id,
    car_mask,
    flip_u,
    accel,
    resample_u,
    init,
    ids_o,
    age_o,
    p_o,
    v_o,
    y_o,
    inv_o,
    k_o,
    logw_o,
    ess_o,
    res_o,
    fp,
    n_sub,
    carry,
    resample_new,
    sampled,
    release,
    n_take_way,
):
    # fp: xi, sigma_a, sigma_p, sigma_v, dt, a_max, delta, d0, T_gap, L, b_max, eps, M_thr,
    #     vd_min, vd_max, ab_min, ab_max, vd_nom, ab_nom
    xi, sigma_a, sigma_p, sigma_v, dt = fp[0], fp[1], fp[2], fp[3], fp[4]
    a_max, delta, d0, T_gap, L, b_max, eps, m_thr = (
        fp[5],
        fp[6],
        fp[7],
        fp[8],
        fp[9],
        fp[10],
        fp[11],
        fp[12],
    )
    E, M, N = p_in.shape
    P = np.empty((N, M))
    V = np.empty((N, M))
    Y = np.empty((N, M), np.bool_)
    INV = np.empty((N, M))
    K = np.empty((N, M))
    NZ = np.empty((N, M))
    A = np.empty((N, M))
    best = np.empty(M)
    blv = np.empty(M)
    has = np.empty(M)
    present = np.empty(N, np.bool_)
    src = np.empty(N, np.int64)
    new = np.empty(N, np.bool_)
    w = np.empty(M)
    lw = np.empty(M)
    idx = np.empty(M, np.int64)
    scratch = np.empty(M)
    half = np.empty(M, np.bool_)
    lw_c = np.empty(M)
    ebits = np.empty(M, np.int64)
    k_new = 0
    log_m = math.log(M)
    for e in range(E):
        # --- associate by car id ---
        any_new = False
        for n in range(N):
            present[n] = ids[e, n] >= 0
            src[n] = -1
            if car_mask[e, n]:
                for k in range(N):
                    if ids[e, k] >= 0 and ids[e, k] == car_id[e, n]:
                        src[n] = k
                        break
            new[n] = car_mask[e, n] and src[n] < 0
            any_new = any_new or new[n]
            ids_o[e, n] = car_id[e, n] if (src[n] >= 0 or new[n]) else -1
            age_o[e, n] = age[e, src[n]] + 1 if src[n] >= 0 else 0
        # --- load car-major buffers, switch intentions (Alg. 4 lines 7-8) ---
        for m in range(M):
            for n in range(N):
                P[n, m] = p_in[e, m, n]
                V[n, m] = v_in[e, m, n]
                Y[n, m] = y_in[e, m, n] ^ (
                    present[n] & (np.float64(flip_u[e, m, n]) < xi)
                )  # no jump
                INV[n, m] = inv_in[e, m, n]
                K[n, m] = k_in[e, m, n]
                NZ[n, m] = sigma_a * np.float64(accel[e, m, n])
        _predict_env(
            P,
            V,
            Y,
            INV,
            K,
            NZ,
            present,
            release and ego_cleared_in[e],
            n_sub,
            dt,
            a_max,
            delta,
            d0,
            T_gap,
            L,
            b_max,
            eps,
            best,
            blv,
            has,
            A,
        )
        # --- weight (line 12-15), normalise, ESS (16-18) ---
        for m in range(M):
            lw[m] = logw_in[e, m] if carry else 0.0
        for n in range(N):
            k = src[n]
            if k < 0:
                continue
            ph = p_hat[e, n]
            vh = v_hat[e, n]
            for m in range(M):
                zp = (P[k, m] - ph) / sigma_p
                zv = (V[k, m] - vh) / sigma_v
                lw[m] += -0.5 * (zp * zp + zv * zv)
        mx = -np.inf
        for m in range(M):
            mx = lw[m] if lw[m] > mx else mx  # noqa: FURB136
        for m in range(M):
            lw_c[m] = lw[m] - mx
        _exp_many(lw_c, w, ebits)
        tot = 0.0
        for m in range(M):
            tot += w[m]
        lse = mx + math.log(tot)
        s2 = 0.0
        for m in range(M):
            w[m] = w[m] / tot
            s2 += w[m] * w[m]
        ess = 1.0 / s2
        ess_o[e] = ess
        need = ess < m_thr or (resample_new and any_new)
        res_o[e] = need
        # --- systematic resampling (lines 19-21) ---
        if need:
            i = 0
            cum_i = w[0]
            for k in range(M):
                u = (resample_u[e] + k) / M
                while i < M - 1 and cum_i <= u:
                    i += 1
                    cum_i = cum_i + w[i] if i < M - 1 else 1.0
                idx[k] = i
            for m in range(M):
                logw_o[e, m] = -log_m
        else:
            for m in range(M):
                idx[m] = m
                logw_o[e, m] = lw[m] - lse
        # --- write back in the new slot order ---
        for m in range(M):
            j = idx[m]
            for n in range(N):
                k = src[n]
                if k >= 0:
                    p_o[e, m, n] = P[k, j]
                    v_o[e, m, n] = V[k, j]
                    y_o[e, m, n] = Y[k, j]
                    inv_o[e, m, n] = INV[k, j]
                    k_o[e, m, n] = K[k, j]
                else:
                    p_o[e, m, n] = 0.0
                    v_o[e, m, n] = 0.0
                    y_o[e, m, n] = False
                    inv_o[e, m, n] = 1.0
                    k_o[e, m, n] = 1.0
        # --- new cars (Algorithm 3) ---
        for n in range(N):
            if not new[n]:
                continue
            z = init[k_new]
            k_new += 1
            _upper_half(z[:, 4], n_take_way, scratch, half)
            for m in range(M):
                y_o[e, m, n] = half[m]
            for m in range(M):
                p_o[e, m, n] = p_hat[e, n] + sigma_p * z[m, 0]
                vv = v_hat[e, n] + sigma_v * z[m, 1]
                v_o[e, m, n] = vv if vv > 0.0 else 0.0  # noqa: FURB136
                if sampled:
                    vd = fp[13] + (fp[14] - fp[13]) * z[m, 2]
                    ab = fp[15] + (fp[16] - fp[15]) * z[m, 3]
                else:
                    vd = fp[17]
                    ab = fp[18]
                inv_o[e, m, n] = 1.0 / vd
                k_o[e, m, n] = 1.0 / (2.0 * math.sqrt(a_max * ab))


def _fp(prm: FilterParams) -> np.ndarray:
    return np.array(
        [
            prm.xi,
            prm.sigma_a,
            prm.sigma_p,
            prm.sigma_v,
            prm.dt_physics,
            prm.a_max,
            prm.delta,
            prm.d0,
            prm.T_gap,
            prm.car_length,
            prm.b_max,
            prm.gap_eps,
            prm.resample_threshold,
            prm.v_desired_min,
            prm.v_desired_max,
            prm.alpha_b_min,
            prm.alpha_b_max,
            prm.v_desired_nominal,
            prm.alpha_b_nominal,
        ],
        np.float64,
    )


def update_numba(
    s: BeliefState, p_hat, v_hat, car_id, car_mask, ego_cleared, noise: StepNoise, prm: FilterParams
) -> BeliefState:
    """One Algorithm-4 update of every environment (numba path, IDM delta = 4 only). Returns a new state."""
    if prm.delta != 4.0:
        raise ValueError("the numba kernel implements delta = 4 (Table 2); use backend='numpy'")
    E, M, N = s.p.shape
    o = BeliefState(
        ids=np.empty((E, N), np.int64),
        age=np.empty((E, N), np.int64),
        p=np.empty((E, M, N)),
        v=np.empty((E, M, N)),
        yld=np.empty((E, M, N), bool),
        inv_vdes=np.empty((E, M, N)),
        k_ab=np.empty((E, M, N)),
        logw=np.empty((E, M)),
        ess=np.empty(E),
        resampled=np.empty(E, bool),
        ego_cleared=np.asarray(ego_cleared, bool).copy(),
    )
    f64 = lambda a: np.ascontiguousarray(a, np.float64)
    c = np.ascontiguousarray
    _update_kernel(
        c(s.ids),
        c(s.age),
        c(s.p),
        c(s.v),
        c(s.yld),
        c(s.inv_vdes),
        c(s.k_ab),
        c(s.logw),
        c(s.ego_cleared),
        f64(p_hat),
        f64(v_hat),
        c(car_id, np.int64),
        c(car_mask, bool),
        c(noise.flip_u),
        c(noise.accel),
        f64(noise.resample_u),
        f64(noise.init).reshape(-1, M, 5),
        o.ids,
        o.age,
        o.p,
        o.v,
        o.yld,
        o.inv_vdes,
        o.k_ab,
        o.logw,
        o.ess,
        o.resampled,
        _fp(prm),
        prm.n_substeps,
        prm.carry_weights,
        prm.resample_on_new_car,
        prm.car_params == "sampled",
        prm.yield_release == "ego_cleared",
        prm.n_take_way,
    )
    return o
