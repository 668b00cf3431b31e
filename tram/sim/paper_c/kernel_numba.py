"""Optional numba kernel of the Paper C decision step: one compiled loop over environments,
physics steps and cars instead of a few hundred small array operations per decision.

Same semantics and the same floating-point operations, in the same order, as
dynamics.decision_step (numpy) and reference.PaperCRefEnv, so the backends give bit-identical
states (tested). The IDM terms and the swept zone interval are the shared compiled ones
(tram/sim/kernel_common.py). Random draws stay outside (the moved-back cars' next intentions
are drawn by the caller, as for numpy).
Importing this module raises ImportError without numba; the simulator then uses numpy.
"""

from __future__ import annotations

import numba
import numpy as np

from tram.sim.kernel_common import idm_free, idm_inter, zone_interval

from .geometry import entry_position, road_end
from .outcomes import PaperCOutcome
from .params import PaperCParams
from .state import PaperCState

_GOAL, _COLLISION = int(PaperCOutcome.GOAL), int(PaperCOutcome.COLLISION)
_TIMEOUT = int(PaperCOutcome.TIMEOUT)


@numba.njit(cache=True, error_model="numpy")
def _kernel(
    ego_p,
    ego_v,
    ego_a,
    substep,
    steps,
    ep_return,
    bidir,
    fallback_steps,
    alive,
    lane,
    p,
    v,
    a,
    vdes,
    stop,
    gen,
    pend_stop,
    action,
    car,
    outcome,
    reward,
    moved,
    pattern,
    fp,
    give_next,
    limit_sub,
    fallback,
):
    # fp: dt, W, ex, idm_a, k, delta, d0, T_gap, L, b_max, eps, ego_inv_vdes, a_max, j_max,
    #     follow_gap, a_max_fb, tau_max, end, entry, goal_d, r_goal, r_coll
    dt, W, ex, ia, k, delta, d0, T, L, b_max, eps = fp[:11]
    ego_inv, a_max, j_max, t_follow, a_fb, tau, end, entry, goal_d, r_goal, r_coll = fp[11:]
    E, C = p.shape
    acc = np.empty(C)
    p1 = np.empty(C)
    v1 = np.empty(C)
    for e in range(E):
        act = action[e]
        safe = act == fallback
        tgt = car[e]
        follow = act >= 2 and act < fallback and alive[e, tgt]
        gw = act == 1 or safe
        lim = a_fb if safe else a_max
        goal = -((W if bidir[e] else 0.0) + 0.5 * W + goal_d)
        g0 = gen[e].copy()
        total = 0.0
        out = 0
        for _ in range(pattern[steps[e] % pattern.size]):
            # cars: IDM with the nearest car ahead in the lane; stopping cars stop at the zone
            for i in range(C):
                if not alive[e, i]:
                    acc[i] = 0.0
                    continue
                lead = -1
                for j in range(C):
                    if j == i or not alive[e, j] or lane[e, j] != lane[e, i]:
                        continue
                    ahead = p[e, j] < p[e, i] or (p[e, j] == p[e, i] and j < i)
                    if ahead and (lead < 0 or p[e, j] >= p[e, lead]):
                        lead = j
                vi = v[e, i]
                a_free = idm_free(vi, 1.0 / vdes[e, i], ia, delta)
                a_lead = 0.0
                if lead >= 0:
                    gap = max(p[e, i] - p[e, lead] - L, eps)
                    a_lead = idm_inter(vi, vi - v[e, lead], gap, ia, k, d0, T)
                a_int = a_lead
                if stop[e, i] and p[e, i] > 0.0:
                    a_int = min(idm_inter(vi, vi, max(p[e, i], eps), ia, k, d0, T), a_lead)
                acc[i] = max(a_free + a_int, -b_max)
            # ego: the action as an IDM target, limited in acceleration and jerk
            ve = ego_v[e]
            a_idm = idm_free(ve, ego_inv, ia, delta)
            if follow:
                d = ego_p[e] + lane[e, tgt] * W - p[e, tgt]
                if d < 0.0:
                    d = t_follow * ve
                a_idm = a_idm + idm_inter(ve, ve - v[e, tgt], max(d, eps), ia, k, d0, T)
            elif gw:
                d = ego_p[e]
                if give_next and ego_p[e] <= 0.0 and bidir[e]:
                    d = ego_p[e] + W
                a_idm = a_idm + idm_inter(ve, ve - 0.0, max(d, eps), ia, k, d0, T)
            a_e = min(max(a_idm, -lim), lim)
            if not safe:
                dj = j_max * dt
                a_e = min(max(a_e, ego_a[e] - dj), ego_a[e] + dj)
            ev1 = max(ve + a_e * dt, 0.0)
            ep1 = ego_p[e] - 0.5 * (ve + ev1) * dt
            # cars: integrate, swept collision test in the zone of each car's lane
            hit = False
            for i in range(C):
                if not alive[e, i]:
                    p1[i], v1[i] = p[e, i], v[e, i]
                    continue
                v1[i] = max(v[e, i] + acc[i] * dt, 0.0)
                p1[i] = p[e, i] - 0.5 * (v[e, i] + v1[i]) * dt
                off = lane[e, i] * W
                elo, ehi = zone_interval(ego_p[e] + off, ep1 + off, ex)
                clo, chi = zone_interval(p[e, i], p1[i], ex)
                if max(clo, elo) < min(chi, ehi):
                    hit = True
            # constant flow: cars at the end of their road re-enter at its start
            for i in range(C):
                if not alive[e, i]:
                    continue
                q = p1[i]
                if q <= end:
                    last = -np.inf
                    for j in range(C):
                        if j != i and alive[e, j] and lane[e, j] == lane[e, i] and p1[j] > last:
                            last = p1[j]
                    q = max(entry, last + L + d0)
                    gen[e, i] += 1
                    stop[e, i] = pend_stop[e, i]
                p[e, i], v[e, i], a[e, i] = q, v1[i], acc[i]
            jq = (a_e - ego_a[e]) / dt / j_max
            penalty = jq * jq * (dt / tau)
            ego_p[e], ego_v[e], ego_a[e] = ep1, ev1, a_e
            substep[e] += 1
            if hit:
                out = _COLLISION
                total += r_coll
                break
            if ep1 <= goal:
                out = _GOAL
                total += r_goal
                break
            total += -penalty
        if out == 0 and substep[e] >= limit_sub:
            out = _TIMEOUT
        outcome[e] = out
        reward[e] = total
        steps[e] += 1
        ep_return[e] += total
        fallback_steps[e] += safe
        for i in range(C):
            moved[e, i] = gen[e, i] != g0[i]


def _float_params(prm: PaperCParams) -> np.ndarray:
    k = 1.0 / (2.0 * np.sqrt(prm.idm_a * prm.idm_b))  # as tram.sim.idm.inv_two_sqrt_ab
    return np.array(
        [
            prm.dt_physics,
            prm.lane_width,
            prm.zone_exit,
            prm.idm_a,
            k,
            prm.delta,
            prm.d0,
            prm.T_gap,
            prm.car_length,
            prm.b_max,
            prm.gap_eps,
            1.0 / prm.ego_v_desired,
            prm.a_max,
            prm.j_max,
            prm.follow_time_gap,
            prm.a_max_fallback,
            prm.time_limit,
            road_end(prm),
            entry_position(prm),
            prm.goal_distance,
            prm.r_goal,
            prm.r_collision,
        ]
    )


def decision_step_numba(s: PaperCState, action: np.ndarray, car: np.ndarray, prm: PaperCParams):
    """Drop-in replacement of dynamics.decision_step; updates `s` in place and returns it."""
    E, C = s.p.shape
    outcome = np.zeros(E, dtype=np.int8)
    reward = np.zeros(E)
    moved = np.zeros((E, C), dtype=bool)
    _kernel(
        s.ego_p,
        s.ego_v,
        s.ego_a,
        s.substep,
        s.steps,
        s.ep_return,
        s.bidir,
        s.fallback_steps,
        s.alive,
        s.lane,
        s.p,
        s.v,
        s.a,
        s.vdes,
        s.stop,
        s.gen,
        s.pend_stop,
        np.ascontiguousarray(action, dtype=np.int64),
        np.ascontiguousarray(car, dtype=np.int64),
        outcome,
        reward,
        moved,
        np.asarray(prm.substep_pattern, dtype=np.int64),
        _float_params(prm),
        prm.give_way_zone == "next",
        prm.limit_substeps,
        prm.fallback_action,
    )
    return s, outcome, reward, moved
