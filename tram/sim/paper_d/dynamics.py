"""Vectorised physics of the Paper D intersection (numpy; batch axis E, car axis C).

One decision step (dt_decision, Table 2) is `n_substeps` physics substeps. Each substep:
accelerations (IDM, eqs. D.8-D.10, behaviour of section 3.1), integration (D.7), swept
collision test, traffic (removal and respawn, section 4.1), termination (sections 3.1, 4.2).
An environment freezes at the first terminal event inside its decision step.
"""

from __future__ import annotations

import numpy as np

from tram.sim import rng
from tram.sim.idm import idm_free_pre, idm_interaction_pre, inv_two_sqrt_ab
from tram.sim.kinematics import integrate, zone_interval

from . import streams
from .outcomes import Outcome
from .params import IntersectionParams
from .state import SimState

_SPAWN_EPS = 1e-9  # s, float tolerance of the respawn countdown


def leaders(p: np.ndarray, alive: np.ndarray, leader_ok: np.ndarray):
    """Index of each car's leader (nearest car ahead in the lane) and whether one exists.

    Cars are ordered in the lane by (p, slot index): car j is ahead of car i if p_j < p_i, or
    p_j == p_i and j < i. The leader is the last leader-capable (`leader_ok`) car ahead in that
    order. Returns (lead (E, C) int, has_lead (E, C) bool).
    """
    C = p.shape[1]
    idx = np.arange(C)
    pi, pj = p[:, :, None], p[:, None, :]
    ahead = leader_ok[:, None, :] & (
        (pj < pi) | ((pj == pi) & (idx[None, None, :] < idx[None, :, None]))
    )
    cand = np.where(ahead, pj, -np.inf)
    lead = (C - 1) - cand[:, :, ::-1].argmax(axis=2)  # among equal p the higher slot is nearer
    return lead, ahead.any(axis=2) & alive


def car_accelerations(s: SimState, ego_cleared: np.ndarray, prm: IntersectionParams) -> np.ndarray:
    """Accelerations of the crossing cars, (E, C).

    Take way: a_free (D.10) plus the interaction with the leader (D.9), i.e. D.8.
    Yield: D.9 against the stop line (d = p, v_leader = 0), min with the leader term (sec. 3.1).
    A yielding car drives on (take way) once released (yielding_mask, yield_release).
    Overtake scenario (sec. 5.6): the conflict car uses D.10 only and is no leader for the
    others (it passes on the opposite lane).
    """
    L, eps = prm.car_length, prm.gap_eps
    leader_ok = s.alive & ~s.overtaker if prm.overtake else s.alive
    lead, has_lead = leaders(s.p, s.alive, leader_ok)
    lp = np.take_along_axis(s.p, lead, axis=1)
    lv = np.take_along_axis(s.v, lead, axis=1)
    gap = np.maximum(s.p - lp - L, eps)
    k = inv_two_sqrt_ab(prm.a_max, s.ab)
    a_free = idm_free_pre(s.v, 1.0 / s.vdes, prm.a_max, prm.delta)
    a_lead = np.where(
        has_lead, idm_interaction_pre(s.v, s.v - lv, gap, prm.a_max, k, prm.d0, prm.T_gap), 0.0
    )
    a_stop = idm_interaction_pre(s.v, s.v, np.maximum(s.p, eps), prm.a_max, k, prm.d0, prm.T_gap)
    a_yield = np.where(has_lead, np.minimum(a_stop, a_lead), a_stop)
    yielding = yielding_mask(s, ego_cleared, prm)
    a = np.where(yielding, a_yield, a_free + a_lead)
    if prm.overtake:
        a = np.where(s.overtaker, a_free, a)
    return np.maximum(a, -prm.b_max)


def yielding_mask(s: SimState, ego_cleared: np.ndarray, prm: IntersectionParams) -> np.ndarray:
    """Cars that currently follow the yield behaviour (yield intention, not yet released).

    Every rule but "never" releases a yielder once ego has cleared the conflict zone; the
    "stand_time" and "ego_stopped_or_far" rules also release it earlier (`released`, latched)."""
    y = s.yld & s.alive
    if prm.yield_release != "never":
        y = y & ~ego_cleared[:, None]
        if prm.yield_release != "ego_cleared":
            y = y & ~s.released
    return y


def released_update(s: SimState, prm: IntersectionParams) -> np.ndarray:
    """`released` after this substep's release test, from the state at the substep start.

    "stand_time": a yielder that has stood still for yield_release_time s drives on.
    "ego_stopped_or_far": a standing yielder drives on when ego stands still or is farther than
    yield_release_distance from the zone. A released car keeps driving (latched) until it
    leaves; its respawned successor starts unreleased."""
    if prm.yield_release == "stand_time":
        cond = s.stand >= prm.release_substeps
    elif prm.yield_release == "ego_stopped_or_far":
        ego_ok = (s.ego_v <= prm.v_stop) | (s.ego_p > prm.yield_release_distance)
        cond = (s.v <= prm.v_stop) & ego_ok[:, None]
    else:
        return s.released
    return s.released | (s.yld & s.alive & cond)


def ego_acceleration(
    ego_p: np.ndarray, ego_v: np.ndarray, action: np.ndarray, prm: IntersectionParams
) -> np.ndarray:
    """Ego acceleration for action 0 = take way (a_free, D.10) and 1 = yield (D.9 with
    d = p_ego_int and v_leader = 0, sec. 3.1). Ego has no car ahead in its lane."""
    a_tw = idm_free_pre(ego_v, 1.0 / prm.ego_v_desired, prm.a_max, prm.delta)
    k = inv_two_sqrt_ab(prm.a_max, prm.ego_alpha_b)
    a_yd = idm_interaction_pre(
        ego_v, ego_v, np.maximum(ego_p, prm.gap_eps), prm.a_max, k, prm.d0, prm.T_gap
    )
    return np.maximum(np.where(action == 1, a_yd, a_tw), -prm.b_max)


def collisions(ego_p0, ego_p1, p0, p1, alive, prm: IntersectionParams) -> np.ndarray:
    """Swept collision test: ego and an alive car occupy the conflict zone at the same time
    during the substep (exact for linear motion within the substep; vehicle lengths counted)."""
    ex = prm.zone_exit
    elo, ehi = zone_interval(ego_p0, ego_p1, ex)
    clo, chi = zone_interval(p0, p1, ex)
    hit = alive & (np.maximum(clo, elo[:, None]) < np.minimum(chi, ehi[:, None]))
    return hit.any(axis=1)


def spawn_room(s: SimState, alive: np.ndarray, p1: np.ndarray, prm: IntersectionParams):
    """Entry position x (E, C) of every slot's next car and whether it has room there (E, C).

    Room: the bumper gap to the nearest car ahead is at least c + v0 * t (respawn_gap_terms,
    v0 the new car's speed) and, for a car entering behind another ("uniform"), the car behind
    keeps c + v * t to the new one. At p_lim nothing is behind."""
    L = prm.car_length
    c, t = prm.respawn_gap_terms
    if prm.respawn_position == "p_lim":
        last = np.where(alive, p1, -np.inf).max(axis=1)
        x = np.full(p1.shape, prm.p_lim)
        return x, (prm.p_lim - (last + L))[:, None] >= (c + s.pend_v * t)
    x = s.pend_p
    pk, xj = p1[:, None, :], x[:, :, None]  # (E, slot j, car k)
    ahead = alive[:, None, :] & (pk <= xj)
    p_a = np.where(ahead, pk, -np.inf).max(axis=2)
    p_b_all = np.where(alive[:, None, :] & ~ahead, pk, np.inf)
    b = p_b_all.argmin(axis=2)
    p_b = np.take_along_axis(p_b_all, b[:, :, None], axis=2)[:, :, 0]
    v_b = np.take_along_axis(s.v, b, axis=1)
    return x, (x - (p_a + L) >= c + s.pend_v * t) & (p_b - (x + L) >= c + v_b * t)


def traffic(s: SimState, p1: np.ndarray, prm: IntersectionParams):
    """Removal of cars that passed the intersection and respawn (section 4.1).

    A car whose rear left the conflict zone is removed; its slot counts down the pre-drawn
    delay and then spawns the pre-drawn next generation at its entry position (spawn_room),
    at most one car per lane and substep: the first ready slot if it has room
    (respawn_queue = "first"), else the first ready slot that has room ("any").
    `s.v` holds the speeds after this substep's integration.
    Returns (changes: dict of SimState fields, spawned (E, C) bool).
    """
    dt = prm.dt_physics
    dead0 = ~s.alive
    timer = np.where(dead0, s.timer - dt, s.timer)
    passed = s.alive & (p1 <= prm.zone_exit)
    alive = s.alive & ~passed
    timer = np.where(passed, s.pend_delay, timer)
    ready = dead0 & (timer <= _SPAWN_EPS)
    x, room = spawn_room(s, alive, p1, prm)
    if prm.respawn_queue == "first":
        first = ready.argmax(axis=1)
        go = ready.any(axis=1) & np.take_along_axis(room, first[:, None], axis=1)[:, 0]
    else:
        ok = ready & room
        first = ok.argmax(axis=1)
        go = ok.any(axis=1)
    spawned = np.zeros_like(ready)
    spawned[np.nonzero(go)[0], first[go]] = True
    alive = alive | spawned
    v = np.where(spawned, s.pend_v, s.v)
    changes = {
        "alive": alive,
        "p": np.where(spawned, x, p1),
        "v": v,
        "vdes": np.where(spawned, s.pend_vdes, s.vdes),
        "ab": np.where(spawned, s.pend_ab, s.ab),
        "yld": np.where(spawned, s.pend_yld, s.yld),
        "overtaker": s.overtaker & ~passed & ~spawned,
        "gen": s.gen + spawned,
        "timer": timer,
        "stand": np.where(alive & ~spawned & (v <= prm.v_stop), s.stand + 1, 0),
        "released": s.released & alive & ~spawned,
    }
    return changes, spawned


def stop_outcome(s: SimState, ego_cleared: np.ndarray, prm: IntersectionParams) -> np.ndarray:
    """After T_stop of ego standstill (secs. 3.1, 4.2): deadlock or safe stop by deadlock_rule.

    "any_yielder": some waiting (unreleased) yielder stands still, anywhere; "near_yielder":
    one stands within deadlock_distance of its line; "all_standing": every other car stands
    still and one of them is a waiting yielder. Otherwise a safe stop."""
    waiting = yielding_mask(s, ego_cleared, prm) & (s.v <= prm.v_stop)
    if prm.deadlock_rule == "near_yielder":
        dead = (waiting & (s.p <= prm.deadlock_distance)).any(axis=1)
    elif prm.deadlock_rule == "all_standing":
        dead = waiting.any(axis=1) & (~s.alive | (s.v <= prm.v_stop)).all(axis=1)
    else:
        dead = waiting.any(axis=1)
    return np.where(dead, Outcome.DEADLOCK, Outcome.SAFE_STOP).astype(np.int8)


def switch_intentions(s: SimState, prm: IntersectionParams) -> SimState:
    """Each car flips its intention with probability intention_switch at the start of a
    decision step (Table 2's xi, as the filter's Alg. 4 l. 7-8 assumes; choice: the thesis
    states xi for the filter only). Eligible: alive, not released, not the overtaker, front
    before its line (p > 0), and for a flip to yield able to stop d0 before the line at b_max
    (p - v^2 / (2 b_max) > d0), so that no car stops inside the conflict zone. Uniforms:
    T_SWITCH at (decision step, slot), so the other draws are unchanged."""
    if prm.intention_switch <= 0.0:
        return s
    slots = np.arange(s.p.shape[1])[None, :]
    u = rng.uniform(s.ep_key[:, None], streams.T_SWITCH, s.steps[:, None], slots)
    can_stop = s.p - s.v * s.v / (2.0 * prm.b_max) > prm.d0
    ok = s.alive & ~s.released & ~s.overtaker & (s.p > 0.0) & (s.yld | can_stop)
    return s.replace(yld=s.yld ^ (ok & (u < prm.intention_switch)))


def accel_noise(s: SimState, prm: IntersectionParams) -> np.ndarray | None:
    """accel_noise * z per car (E, C), z ~ N(0, 1) drawn per decision step and held over its
    substeps, as the filter's prediction does (Alg. 4 l. 9); None when accel_noise = 0.
    z: the high half of T_ACCEL at (decision step, slot), by inversion (rng.normal_pair_icdf)."""
    if prm.accel_noise <= 0.0:
        return None
    slots = np.arange(s.p.shape[1])[None, :]
    z, _ = rng.normal_pair_icdf(s.ep_key[:, None], streams.T_ACCEL, s.steps[:, None], slots)
    return prm.accel_noise * z


def physics_substep(
    s: SimState, action: np.ndarray, prm: IntersectionParams, noise: np.ndarray | None = None
):
    """One physics substep for every environment. Returns (new state, outcome (E,) int8).
    `noise`: the acceleration noise of the decision step (accel_noise), added after b_max."""
    dt = prm.dt_physics
    ego_cleared0 = s.ego_p <= prm.zone_exit
    if prm.yield_release in ("stand_time", "ego_stopped_or_far"):
        s = s.replace(released=released_update(s, prm))
    a = car_accelerations(s, ego_cleared0, prm)
    if noise is not None:
        a = a + noise
    a_e = ego_acceleration(s.ego_p, s.ego_v, action, prm)
    p1, v1 = integrate(s.p, s.v, a, dt)
    p1 = np.where(s.alive, p1, s.p)
    v1 = np.where(s.alive, v1, s.v)
    ego_p1, ego_v1 = integrate(s.ego_p, s.ego_v, a_e, dt)
    hit = collisions(s.ego_p, ego_p1, s.p, p1, s.alive, prm)
    changes, _ = traffic(s.replace(v=v1), p1, prm)
    stop_count = np.where(ego_v1 <= prm.v_stop, s.stop_count + 1, 0)
    n = s.replace(
        ego_p=ego_p1, ego_v=ego_v1, stop_count=stop_count, substep=s.substep + 1, **changes
    )
    ego_cleared = ego_p1 <= prm.zone_exit
    goal = ego_p1 <= -(prm.lane_width + prm.goal_distance)
    stopped = stop_count >= prm.stop_substeps
    out = np.where(
        hit,
        np.int8(Outcome.COLLISION),
        np.where(
            goal,
            np.int8(Outcome.GOAL),
            np.where(stopped, stop_outcome(n, ego_cleared, prm), np.int8(0)),
        ),
    ).astype(np.int8)
    return n, out


def reward_table(prm: IntersectionParams) -> np.ndarray:
    """Reward per outcome code (sec. 4.2); NONE and TIMEOUT get the step reward."""
    return np.array(
        [prm.r_step, prm.r_goal, prm.r_collision, prm.r_safe_stop, prm.r_deadlock, prm.r_step]
    )


def decision_step(s: SimState, action: np.ndarray, prm: IntersectionParams):
    """All physics substeps of one decision step (numpy path), after the intention switch and
    the acceleration-noise draw of the step (switch_intentions, accel_noise).

    Returns (state, outcome (E,) int8, reward (E,), spawned (E, C) bool: slots whose car
    generation changed, so the caller draws their next pending generation).
    """
    E = s.ego_p.shape[0]
    action = np.asarray(action)
    outcome = np.zeros(E, dtype=np.int8)
    active = np.ones(E, dtype=bool)
    gen0 = s.gen
    s = switch_intentions(s, prm)
    noise = accel_noise(s, prm)
    for _ in range(prm.n_substeps):
        n, out = physics_substep(s, action, prm, noise)
        s = n.select(active, s)
        outcome = np.where(active, out, outcome)
        active = active & (out == 0)
        if not active.any():
            break
    timeout = (outcome == 0) & (s.substep >= prm.limit_substeps)
    outcome = np.where(timeout, np.int8(Outcome.TIMEOUT), outcome).astype(np.int8)
    reward = reward_table(prm)[outcome]
    s = s.replace(steps=s.steps + 1, ep_return=s.ep_return + reward)
    return s, outcome, reward, s.gen != gen0
