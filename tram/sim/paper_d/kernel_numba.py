"""Optional numba kernels for the physics substeps of a decision step, resets and observations.

Same semantics and the same floating-point operations as dynamics.decision_step,
spawn.reset_slots and observation.observe (numpy) and reference.RefEnv; one compiled loop over
environments, substeps and cars instead of a few hundred small array operations. The
observation noise takes its log from numpy (the same SIMD log as the numpy path, which can
differ from libm's in the last bit), so observations too are bit-identical across backends.
Importing this module raises ImportError without numba, and the simulator then falls back to
numpy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tram.sim import rng as _rng
from tram.sim.kernel_common import idm_free, idm_inter, zone_interval

from . import streams
from .dynamics import accel_noise, reward_table, switch_intentions
from .outcomes import Outcome
from .params import IntersectionParams
from .state import SimState

_SPAWN_EPS = 1e-9
_S30, _S27, _S31, _S32, _S11, _S56 = (np.uint64(k) for k in (30, 27, 31, 32, 11, 56))
_M1, _M2, _GOLD, _LOW32 = (
    np.uint64(_rng.M1),
    np.uint64(_rng.M2),
    np.uint64(_rng.GOLDEN),
    np.uint64(0xFFFFFFFF),
)
_TWO_M53, _TWO_M32, _TWO_PI = 2.0**-53, 2.0**-32, 2.0 * math.pi
_T_INIT_P, _T_V0, _T_VDES, _T_AB, _T_YIELD, _T_DELAY, _T_CONFLICT, _T_NOISE = (
    np.uint64(t)
    for t in (
        streams.T_INIT_P,
        streams.T_V0,
        streams.T_VDES,
        streams.T_ALPHA_B,
        streams.T_YIELD,
        streams.T_DELAY,
        streams.T_CONFLICT,
        streams.T_NOISE,
    )
)


# --- counter RNG (bit-identical to rng.py) -----------------------------------------------------
@numba.njit(cache=True, inline="always", error_model="numpy")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _bits(key, tag, a, b):
    w = (tag << _S56) | (np.uint64(a) << _S32) | np.uint64(b)
    return _mix(key + w * _GOLD)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _uniform(key, tag, a, b):
    return np.float64(_bits(key, tag, a, b) >> _S11) * _TWO_M53


@numba.njit(cache=True, inline="always", error_model="numpy")
def _draw_pending(e, j, key, gen, pend_delay, pend_v, pend_vdes, pend_ab, pend_yld, pend_p, rp):
    # rp: v0_min, v0_max, vd_min, vd_max, ab_min, ab_max, p_yield, delay_min, delay_max,
    # p_spawn_min, p_lim
    g = gen + 1
    pend_v[e, j] = rp[0] + (rp[1] - rp[0]) * _uniform(key, _T_V0, j, g)
    pend_vdes[e, j] = rp[2] + (rp[3] - rp[2]) * _uniform(key, _T_VDES, j, g)
    pend_ab[e, j] = rp[4] + (rp[5] - rp[4]) * _uniform(key, _T_AB, j, g)
    pend_yld[e, j] = _uniform(key, _T_YIELD, j, g) < rp[6]
    pend_delay[e, j] = rp[7] + (rp[8] - rp[7]) * _uniform(key, _T_DELAY, j, g)
    pend_p[e, j] = rp[9] + (rp[10] - rp[9]) * _uniform(key, _T_INIT_P, j, g)


_COLLISION, _GOAL, _SAFE_STOP, _DEADLOCK, _TIMEOUT = (
    int(Outcome.COLLISION),
    int(Outcome.GOAL),
    int(Outcome.SAFE_STOP),
    int(Outcome.DEADLOCK),
    int(Outcome.TIMEOUT),
)


@numba.njit(cache=True, error_model="numpy")
def _kernel(
    ep_key,
    rp,
    ego_p,
    ego_v,
    stop_count,
    substep,
    alive,
    p,
    v,
    vdes,
    ab,
    yld,
    overtaker,
    gen,
    timer,
    stand,
    released,
    pend_delay,
    pend_v,
    pend_vdes,
    pend_ab,
    pend_yld,
    pend_p,
    action,
    outcome,
    n_sub,
    dt,
    ex,
    goal_p,
    a_max,
    delta,
    d0,
    T_gap,
    L,
    b_max,
    eps,
    ego_vdes,
    ego_ab,
    v_stop,
    stop_sub,
    limit_sub,
    p_lim,
    overtake,
    release,
    rel_mode,
    rel_sub,
    rel_dist,
    dl_mode,
    dl_dist,
    gap_c,
    gap_t,
    queue_any,
    uniform_pos,
    noise,
    use_noise,
):
    # noise: acceleration noise (E, C) of this decision step, added after b_max if use_noise;
    # release: yielders drive on once ego cleared the zone (every yield_release but "never");
    # rel_mode 1 "stand_time", 2 "ego_stopped_or_far" (else no earlier release);
    # dl_mode 0 "any_yielder", 1 "near_yielder", 2 "all_standing"
    E, C = p.shape
    acc = np.zeros(C)
    inv_vd = np.empty(C)
    kab = np.empty(C)
    cp = np.empty(C)  # per-env working copies (kept out of the big arrays in the inner loop)
    cv = np.empty(C)
    cal = np.empty(C, dtype=np.bool_)
    cyl = np.empty(C, dtype=np.bool_)
    cov = np.empty(C, dtype=np.bool_)
    crel = np.empty(C, dtype=np.bool_)
    rdy = np.empty(C, dtype=np.bool_)
    cst = np.empty(C, dtype=np.int64)
    order = np.empty(C, dtype=np.int64)
    ego_inv_vd = 1.0 / ego_vdes
    ego_k = 1.0 / (2.0 * math.sqrt(a_max * ego_ab))
    for e in range(E):
        out = 0
        ep = ego_p[e]
        ev = ego_v[e]
        sc = stop_count[e]
        ss = substep[e]
        yield_action = action[e] == 1
        for i in range(C):
            cp[i] = p[e, i]
            cv[i] = v[e, i]
            cal[i] = alive[e, i]
            cyl[i] = yld[e, i]
            cov[i] = overtake and overtaker[e, i]
            crel[i] = released[e, i]
            cst[i] = stand[e, i]
            inv_vd[i] = 1.0 / vdes[e, i]
            kab[i] = 1.0 / (2.0 * math.sqrt(a_max * ab[e, i]))
        for _k in range(n_sub):
            yielding_on = not (release and ep <= ex)
            if rel_mode == 1 or rel_mode == 2:  # latched release (dynamics.released_update)
                ego_ok = ev <= v_stop or ep > rel_dist
                for i in range(C):
                    if cal[i] and cyl[i] and not crel[i]:
                        if rel_mode == 1:
                            if cst[i] >= rel_sub:
                                crel[i] = True
                        elif cv[i] <= v_stop and ego_ok:
                            crel[i] = True
            # accelerations (eqs. D.8-D.10, sec. 3.1); lane order by (p, slot), insertion sort
            n = 0
            for i in range(C):
                if cal[i]:
                    pi = cp[i]
                    m = n
                    while m > 0 and cp[order[m - 1]] > pi:
                        order[m] = order[m - 1]
                        m -= 1
                    order[m] = i
                    n += 1
            prev = -1  # nearest car ahead that can be a leader
            for r in range(n):
                i = order[r]
                lead = prev
                if not cov[i]:
                    prev = i
                vi = cv[i]
                a_free = idm_free(vi, inv_vd[i], a_max, delta)
                a_lead = 0.0
                if lead >= 0:
                    gap = max(cp[i] - cp[lead] - L, eps)
                    a_lead = idm_inter(vi, vi - cv[lead], gap, a_max, kab[i], d0, T_gap)
                if cov[i]:
                    a = a_free
                elif cyl[i] and yielding_on and not crel[i]:
                    a = idm_inter(vi, vi, max(cp[i], eps), a_max, kab[i], d0, T_gap)
                    if lead >= 0:
                        a = min(a, a_lead)
                else:
                    a = a_free + a_lead
                acc[i] = max(a, -b_max)
                if use_noise:
                    acc[i] += noise[e, i]
            if yield_action:
                a_e = idm_inter(ev, ev, max(ep, eps), a_max, ego_k, d0, T_gap)
            else:
                a_e = idm_free(ev, ego_inv_vd, a_max, delta)
            a_e = max(a_e, -b_max)
            # integration (eq. D.7) and swept collision test
            ev1 = max(ev + a_e * dt, 0.0)
            ep1 = ep - 0.5 * (ev + ev1) * dt
            if ep1 >= 0.0 or ep <= ex:  # ego not in the zone during this substep
                elo, ehi = 1.0, 0.0
            else:
                elo, ehi = zone_interval(ep, ep1, ex)
            ego_in = elo < ehi
            hit = False
            for i in range(C):
                rdy[i] = False
                if cal[i]:
                    v1 = max(cv[i] + acc[i] * dt, 0.0)
                    p1 = cp[i] - 0.5 * (cv[i] + v1) * dt
                    if ego_in:
                        clo, chi = zone_interval(cp[i], p1, ex)
                        if max(clo, elo) < min(chi, ehi):
                            hit = True
                    cp[i] = p1
                    cv[i] = v1
                    cst[i] = cst[i] + 1 if v1 <= v_stop else 0
                    if p1 <= ex:  # traffic: the car passed the intersection (sec. 4.1)
                        cal[i] = False
                        cov[i] = False
                        crel[i] = False
                        cst[i] = 0
                        timer[e, i] = pend_delay[e, i]
                else:
                    timer[e, i] -= dt
                    rdy[i] = timer[e, i] <= _SPAWN_EPS
            first = -1  # respawn: the first ready slot with room (dynamics.spawn_room)
            x = p_lim
            for j in range(C):
                if not rdy[j]:
                    continue
                x = pend_p[e, j] if uniform_pos else p_lim
                p_a = -np.inf
                p_b = np.inf
                v_b = 0.0
                for k in range(C):
                    if cal[k]:
                        if not uniform_pos or cp[k] <= x:
                            p_a = max(p_a, cp[k])
                        elif cp[k] < p_b:
                            p_b = cp[k]
                            v_b = cv[k]
                room = x - (p_a + L) >= gap_c + pend_v[e, j] * gap_t
                if uniform_pos:
                    room = room and p_b - (x + L) >= gap_c + v_b * gap_t
                if room:
                    first = j
                    break
                if not queue_any:
                    break
            if first >= 0:
                cal[first] = True
                cp[first] = x
                cst[first] = 0
                crel[first] = False
                cv[first] = pend_v[e, first]
                vdes[e, first] = pend_vdes[e, first]
                ab[e, first] = pend_ab[e, first]
                cyl[first] = pend_yld[e, first]
                gen[e, first] += 1
                inv_vd[first] = 1.0 / vdes[e, first]
                kab[first] = 1.0 / (2.0 * math.sqrt(a_max * ab[e, first]))
                _draw_pending(
                    e,
                    first,
                    ep_key[e],
                    gen[e, first],
                    pend_delay,
                    pend_v,
                    pend_vdes,
                    pend_ab,
                    pend_yld,
                    pend_p,
                    rp,
                )
            ep = ep1
            ev = ev1
            sc = sc + 1 if ev1 <= v_stop else 0
            ss += 1
            # termination (secs. 3.1, 4.2)
            if hit:
                out = _COLLISION
            elif ep1 <= goal_p:
                out = _GOAL
            elif sc >= stop_sub:
                still_yielding = not (release and ep1 <= ex)
                waiting = False
                all_stand = True
                for i in range(C):
                    if cal[i]:
                        standing = cv[i] <= v_stop
                        if not standing:
                            all_stand = False
                        near = dl_mode != 1 or cp[i] <= dl_dist
                        if cyl[i] and still_yielding and not crel[i] and standing and near:
                            waiting = True
                out = _DEADLOCK if waiting and (dl_mode != 2 or all_stand) else _SAFE_STOP
            if out != 0:
                break
        if out == 0 and ss >= limit_sub:
            out = _TIMEOUT
        outcome[e] = out
        ego_p[e] = ep
        ego_v[e] = ev
        stop_count[e] = sc
        substep[e] = ss
        for i in range(C):
            p[e, i] = cp[i]
            v[e, i] = cv[i]
            alive[e, i] = cal[i]
            yld[e, i] = cyl[i]
            overtaker[e, i] = overtaker[e, i] and cov[i]
            released[e, i] = crel[i]
            stand[e, i] = cst[i]


@numba.njit(cache=True, error_model="numpy")
def _reset_kernel(
    env,
    episodes,
    seed_mix,
    rp,
    geo,
    overtake,
    ego_p,
    ego_v,
    stop_count,
    substep,
    steps,
    ep_index,
    ep_key,
    ep_return,
    alive,
    p,
    v,
    vdes,
    ab,
    yld,
    overtaker,
    gen,
    timer,
    stand,
    released,
    pend_delay,
    pend_v,
    pend_vdes,
    pend_ab,
    pend_yld,
    pend_p,
):
    # geo: p_spawn_min, spacing, span, ego_v0, ego_start_min, ego_start_max
    C = p.shape[1]
    xs = np.empty(C)
    for k in range(env.shape[0]):
        e = env[k]
        key = _mix(seed_mix ^ np.uint64(episodes[k]))
        for j in range(C):  # sorted uniforms (insertion sort)
            x = _uniform(key, _T_INIT_P, j, 0) * geo[2]
            m = j
            while m > 0 and xs[m - 1] > x:
                xs[m] = xs[m - 1]
                m -= 1
            xs[m] = x
        for j in range(C):
            alive[e, j] = True
            p[e, j] = geo[0] + xs[j] + j * geo[1]
            v[e, j] = rp[0] + (rp[1] - rp[0]) * _uniform(key, _T_V0, j, 0)
            vdes[e, j] = rp[2] + (rp[3] - rp[2]) * _uniform(key, _T_VDES, j, 0)
            ab[e, j] = rp[4] + (rp[5] - rp[4]) * _uniform(key, _T_AB, j, 0)
            yld[e, j] = _uniform(key, _T_YIELD, j, 0) < rp[6]
            overtaker[e, j] = False
            gen[e, j] = 0
            timer[e, j] = 0.0
            stand[e, j] = 0
            released[e, j] = False
            _draw_pending(
                e, j, key, 0, pend_delay, pend_v, pend_vdes, pend_ab, pend_yld, pend_p, rp
            )
        c = min(np.int64(_uniform(key, _T_CONFLICT, 0, 0) * C), C - 1)
        if overtake:
            overtaker[e, c] = True
            yld[e, c] = False
        tti = p[e, c] / v[e, c]
        ego_p[e] = min(max(geo[3] * tti, geo[4]), geo[5])
        ego_v[e] = geo[3]
        stop_count[e] = 0
        substep[e] = 0
        steps[e] = 0
        ep_index[e] = episodes[k]
        ep_key[e] = key
        ep_return[e] = 0.0


@numba.njit(cache=True, error_model="numpy")
def _noise_uniforms(rows, ep_key, steps, u1, th):
    """Box-Muller inputs of the observation noise (D.13-D.14) of every slot of the envs `rows`:
    u1 in (0, 1] (log taken by numpy, as in observation.noisy_cars) and th = 2 pi u2."""
    C = u1.shape[1]
    for r in range(rows.shape[0]):
        e = rows[r]
        key = ep_key[e]
        t = steps[e]
        for j in range(C):
            h = _bits(key, _T_NOISE, t, j)
            u1[r, j] = (np.float64(h >> _S32) + 1.0) * _TWO_M32
            th[r, j] = _TWO_PI * (np.float64(h & _LOW32) * _TWO_M32)


@numba.njit(cache=True, error_model="numpy")
def _observe_kernel(
    rows,
    observed,
    F,
    sig_p,
    sig_v,
    ego_off,
    dt,
    logu,
    th,
    ep_index,
    ego_p,
    ego_v,
    stop_count,
    alive,
    p,
    v,
    yld,
    released,
    gen,
    obs,
    oracle,
    mask,
    car_id,
    intention,
):
    """Row r of every output is env rows[r]. logu, th: log(u1) and 2 pi u2 of the noise of row r
    (observed mode only; see _noise_uniforms). Slots sorted by (observed or true distance, slot)
    with a stable insertion sort; absent slots -1. F: car features of obs, 2 (observed: noisy
    p, v; true: exact p, v) or 4 (oracle, where obs may be oracle itself)."""
    C = p.shape[1]
    N = mask.shape[1]
    xs = np.empty(C)
    ph = np.empty(C)
    vh = np.empty(C)
    order = np.empty(C, dtype=np.int64)
    for r in range(rows.shape[0]):
        e = rows[r]
        n = 0
        for j in range(C):
            if not alive[e, j]:
                continue
            if observed:
                rr = math.sqrt(-2.0 * logu[r, j])
                t = th[r, j]
                ph[j] = p[e, j] + sig_p * (rr * math.cos(t))
                vh[j] = v[e, j] + sig_v * (rr * math.sin(t))
                x = ph[j]
            else:
                x = p[e, j]
            m = n  # stable insertion sort by (x, slot)
            while m > 0 and xs[m - 1] > x:
                xs[m] = xs[m - 1]
                order[m] = order[m - 1]
                m -= 1
            xs[m] = x
            order[m] = j
            n += 1
        ego0 = ego_p[e] + ego_off
        ego1 = ego_p[e]
        ego2 = ego_v[e]
        ego3 = stop_count[e] * dt
        obs[r, 0] = ego0
        obs[r, 1] = ego1
        obs[r, 2] = ego2
        obs[r, 3] = ego3
        oracle[r, 0] = ego0
        oracle[r, 1] = ego1
        oracle[r, 2] = ego2
        oracle[r, 3] = ego3
        for m in range(N):
            o = 4 + 4 * m
            q = 4 + F * m
            if m < n:
                j = order[m]
                y = yld[e, j] and not released[e, j]  # the intention that drives the car now
                oracle[r, o] = p[e, j]
                oracle[r, o + 1] = v[e, j]
                oracle[r, o + 2] = 0.0 if y else 1.0
                oracle[r, o + 3] = 1.0 if y else 0.0
                if observed:
                    obs[r, q] = ph[j]
                    obs[r, q + 1] = vh[j]
                elif F == 2:
                    obs[r, q] = p[e, j]
                    obs[r, q + 1] = v[e, j]
                mask[r, m] = True
                car_id[r, m] = (ep_index[e] << 20) | (j << 16) | gen[e, j]
                intention[r, m] = 1 if y else 0
            else:
                for f in range(4):
                    oracle[r, o + f] = -1.0
                if F == 2:
                    obs[r, q] = -1.0
                    obs[r, q + 1] = -1.0
                mask[r, m] = False
                car_id[r, m] = -1
                intention[r, m] = -1


def _rand_params(prm: IntersectionParams) -> np.ndarray:
    return np.array(
        [
            prm.v0_min,
            prm.v0_max,
            prm.v_desired_min,
            prm.v_desired_max,
            prm.alpha_b_min,
            prm.alpha_b_max,
            prm.p_yield,
            prm.respawn_delay_min,
            prm.respawn_delay_max,
            prm.p_spawn_min,
            prm.p_lim,
        ]
    )


_NO_NOISE = np.empty((0, 0))
_RELEASE_MODES = {"ego_cleared": 0, "stand_time": 1, "ego_stopped_or_far": 2, "never": 3}
_DEADLOCK_MODES = {"any_yielder": 0, "near_yielder": 1, "all_standing": 2}


def decision_step_numba(
    s: SimState, action: np.ndarray, prm: IntersectionParams, inplace: bool = False
):
    """Drop-in replacement of dynamics.decision_step (on a copy of the state unless inplace).

    The next pending generation of a spawned slot is drawn inside the kernel, so the returned
    `spawned` mask is all False (nothing left for the caller to draw)."""
    if not inplace:
        s = s.copy()
    E = s.ego_p.shape[0]
    action = np.ascontiguousarray(np.asarray(action, dtype=np.int64).reshape(E))
    outcome = np.zeros(E, dtype=np.int8)
    gap_c, gap_t = prm.respawn_gap_terms
    if prm.intention_switch > 0.0:  # drawn by numpy, as on the numpy path
        s.yld[...] = switch_intentions(s, prm).yld
    noise = accel_noise(s, prm)
    _kernel(
        s.ep_key,
        _rand_params(prm),
        s.ego_p,
        s.ego_v,
        s.stop_count,
        s.substep,
        s.alive,
        s.p,
        s.v,
        s.vdes,
        s.ab,
        s.yld,
        s.overtaker,
        s.gen,
        s.timer,
        s.stand,
        s.released,
        s.pend_delay,
        s.pend_v,
        s.pend_vdes,
        s.pend_ab,
        s.pend_yld,
        s.pend_p,
        action,
        outcome,
        prm.n_substeps,
        prm.dt_physics,
        prm.zone_exit,
        -(prm.lane_width + prm.goal_distance),
        prm.a_max,
        prm.delta,
        prm.d0,
        prm.T_gap,
        prm.car_length,
        prm.b_max,
        prm.gap_eps,
        prm.ego_v_desired,
        prm.ego_alpha_b,
        prm.v_stop,
        prm.stop_substeps,
        prm.limit_substeps,
        prm.p_lim,
        prm.overtake,
        prm.yield_release != "never",
        _RELEASE_MODES[prm.yield_release],
        prm.release_substeps,
        prm.yield_release_distance,
        _DEADLOCK_MODES[prm.deadlock_rule],
        prm.deadlock_distance,
        gap_c,
        gap_t,
        prm.respawn_queue == "any",
        prm.respawn_position == "uniform",
        _NO_NOISE if noise is None else np.ascontiguousarray(noise),
        noise is not None,
    )
    reward = reward_table(prm)[outcome]
    s.steps += 1
    s.ep_return += reward
    return s, outcome, reward, np.zeros(s.gen.shape, dtype=bool)


def reset_slots_numba(
    s: SimState, env: np.ndarray, episodes: np.ndarray, seed: int, prm: IntersectionParams
) -> None:
    """Same as spawn.reset_slots, in place."""
    C = prm.n_cars
    spacing = prm.car_length + prm.d0
    geo = np.array(
        [
            prm.p_spawn_min,
            spacing,
            prm.p_lim - prm.p_spawn_min - (C - 1) * spacing,
            prm.ego_v0,
            prm.ego_start_min,
            prm.ego_start_max,
        ]
    )
    seed_mix = np.uint64(_rng.mix64_scalar(seed + _rng.GOLDEN))
    _reset_kernel(
        np.ascontiguousarray(env, dtype=np.int64),
        np.ascontiguousarray(episodes, dtype=np.int64),
        seed_mix,
        _rand_params(prm),
        geo,
        prm.overtake,
        s.ego_p,
        s.ego_v,
        s.stop_count,
        s.substep,
        s.steps,
        s.ep_index,
        s.ep_key,
        s.ep_return,
        s.alive,
        s.p,
        s.v,
        s.vdes,
        s.ab,
        s.yld,
        s.overtaker,
        s.gen,
        s.timer,
        s.stand,
        s.released,
        s.pend_delay,
        s.pend_v,
        s.pend_vdes,
        s.pend_ab,
        s.pend_yld,
        s.pend_p,
    )


def observe_numba(s: SimState, prm: IntersectionParams, mode: str, rows: np.ndarray | None = None):
    """Same as observation.observe for the environments `rows` (all when None), bit for bit.

    The noise is drawn as in observation.noisy_cars: counter-RNG hash and Box-Muller inputs in
    numba, the log by numpy (the same SIMD log as the numpy path), the rest fused with the sort
    and the -1 filling into one pass that writes the preallocated outputs."""
    E = s.ego_p.shape[0]
    rows = np.arange(E) if rows is None else np.ascontiguousarray(rows, dtype=np.int64)
    n, N, C = rows.shape[0], prm.n_obs_cars, s.p.shape[1]
    observed = mode == "observed"
    F = 4 if mode == "oracle" else 2
    obs = np.empty((n, 4 + N * F), dtype=np.float32)
    oracle = np.empty((n, 4 + N * 4), dtype=np.float32) if F == 2 else obs
    mask = np.empty((n, N), dtype=bool)
    car_id = np.empty((n, N), dtype=np.int64)
    intention = np.empty((n, N), dtype=np.int8)
    if observed:
        u1 = np.empty((n, C))
        th = np.empty((n, C))
        _noise_uniforms(rows, s.ep_key, s.steps, u1, th)
        np.log(u1, out=u1)
    else:
        u1 = th = _NO_NOISE
    _observe_kernel(
        rows,
        observed,
        F,
        prm.sigma_p,
        prm.sigma_v,
        prm.lane_width + prm.goal_distance,
        prm.dt_physics,
        u1,
        th,
        s.ep_index,
        s.ego_p,
        s.ego_v,
        s.stop_count,
        s.alive,
        s.p,
        s.v,
        s.yld,
        s.released,
        s.gen,
        obs,
        oracle,
        mask,
        car_id,
        intention,
    )
    if F == 4:
        oracle = obs.copy()
    return obs, oracle, mask, car_id, intention
