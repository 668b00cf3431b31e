"""Vectorised physics of the Paper C intersection (numpy; batch axis E, car axis C).

One decision step (4 Hz) is `substep_pattern[t % len]` physics steps of dt = 0.04 s (25 Hz),
t the decision index in the episode. Each physics step: car accelerations (IDM with time gap
1 s; stopping cars stop at the start of the intersection, Sect. 3.1), ego acceleration (the
chosen action as an IDM target, limited in acceleration and jerk, Sect. 3.2; or a_safe,
Sect. 3.3), integration, swept collision test per conflict zone, moving cars that reached the
end of their road back to its start, goal test. An environment freezes at its first terminal
event inside the decision step; environments with fewer physics steps this decision freeze
after their last one.
"""

from __future__ import annotations

import numpy as np

from tram.sim.idm import idm_free_pre, idm_interaction_pre, inv_two_sqrt_ab
from tram.sim.kinematics import integrate, zone_interval

from .geometry import (
    entry_position,
    give_way_distance,
    goal_position,
    road_end,
    zone_offset,
)
from .outcomes import PaperCOutcome
from .params import PaperCParams
from .state import PaperCState

TAKE_WAY, GIVE_WAY, FOLLOW_FIRST = 0, 1, 2

#: the fields a physics step changes (the rest are constant within a decision step)
_MOVING = ("ego_p", "ego_v", "ego_a", "substep", "p", "v", "a", "stop", "gen")


def lane_leaders(p: np.ndarray, alive: np.ndarray, lane: np.ndarray):
    """Each car's leader: the nearest alive car ahead in its own lane, cars ordered by
    (p, slot) as in tram.sim.paper_d.dynamics.leaders (one sort per env instead of the pairwise
    comparison; same result). Returns (lead (E, C) int, has_lead (E, C) bool)."""
    E, C = p.shape
    group = np.where(alive, lane, 2)  # absent cars sort into a group of their own
    order = np.lexsort((p, group), axis=1)  # stable: equal p keeps slot order
    rows = np.arange(E)[:, None]
    g = group[rows, order]
    lead = np.zeros((E, C), dtype=np.int64)
    has_lead = np.zeros((E, C), dtype=bool)
    lead[rows, order[:, 1:]] = order[:, :-1]
    has_lead[rows, order[:, 1:]] = (g[:, 1:] == g[:, :-1]) & (g[:, 1:] < 2)
    return lead, has_lead


def car_accelerations(s: PaperCState, prm: PaperCParams) -> np.ndarray:
    """Accelerations of the surrounding cars, (E, C): IDM (free term plus the interaction with
    the car ahead in the same lane). A stopping car treats the start of its conflict zone as a
    standing obstacle (the nearer of it and the car ahead counts) until its front has passed
    that point; a car that could not stop before it drives through. Cars ignore ego (Sect. 3.1).
    """
    L, eps = prm.car_length, prm.gap_eps
    lead, has_lead = lane_leaders(s.p, s.alive, s.lane)
    rows = np.arange(s.p.shape[0])[:, None]
    lp, lv = s.p[rows, lead], s.v[rows, lead]
    k = inv_two_sqrt_ab(prm.idm_a, prm.idm_b)
    a_free = idm_free_pre(s.v, 1.0 / s.vdes, prm.idm_a, prm.delta)
    gap = np.maximum(s.p - lp - L, eps)
    a_lead = idm_interaction_pre(s.v, s.v - lv, gap, prm.idm_a, k, prm.d0, prm.T_gap)
    a_lead = np.where(has_lead, a_lead, 0.0)
    a_line = idm_interaction_pre(s.v, s.v, np.maximum(s.p, eps), prm.idm_a, k, prm.d0, prm.T_gap)
    stopping = s.stop & (s.p > 0.0)
    a_int = np.where(stopping, np.minimum(a_line, a_lead), a_lead)
    return np.maximum(a_free + a_int, -prm.b_max)


def follow_target(s: PaperCState, car: np.ndarray, prm: PaperCParams):
    """'Follow car j' (Sect. 3.2): target distance p_e^{c,j} - p_o^{c,j} and target speed v_o^j;
    when car j is farther from its crossing point than ego, the distance of time gap
    follow_time_gap at ego's speed. Returns (distance, speed), (E,)."""
    rows = np.arange(car.shape[0])
    p_o = s.p[rows, car]
    d = s.ego_p + zone_offset(s.lane[rows, car], prm) - p_o
    d = np.where(d < 0.0, prm.follow_time_gap * s.ego_v, d)
    return np.maximum(d, prm.gap_eps), s.v[rows, car]


def ego_acceleration(
    s: PaperCState, action: np.ndarray, car: np.ndarray, prm: PaperCParams
) -> np.ndarray:
    """Ego's acceleration for one physics step. Every action is an IDM target (Sect. 3.2):
    take way = empty road (free term only); give way = standing obstacle at the start of the
    intersection; follow car j = obstacle at p_e^{c,j} - p_o^{c,j} moving at v_o^j. The IDM
    output is clipped to [-a_max, a_max] and moved at most j_max * dt from the previous
    acceleration. a_safe (action == fallback_action) is give way with a_max_fallback and no jerk
    limit (Sect. 3.3). Following an absent car (Q-masked for learners) is take way."""
    dt = prm.dt_physics
    follow = (action >= FOLLOW_FIRST) & (action < prm.fallback_action)
    follow = follow & s.alive[np.arange(action.shape[0]), car]
    gw = (action == GIVE_WAY) | (action == prm.fallback_action)
    d_f, v_f = follow_target(s, car, prm)
    d = np.where(follow, d_f, give_way_distance(s.ego_p, s.bidir, prm))
    v_target = np.where(follow, v_f, 0.0)
    k = inv_two_sqrt_ab(prm.idm_a, prm.idm_b)
    a_free = idm_free_pre(s.ego_v, 1.0 / prm.ego_v_desired, prm.idm_a, prm.delta)
    a_int = idm_interaction_pre(s.ego_v, s.ego_v - v_target, d, prm.idm_a, k, prm.d0, prm.T_gap)
    a_idm = a_free + np.where(follow | gw, a_int, 0.0)
    safe = action == prm.fallback_action
    lim = np.where(safe, prm.a_max_fallback, prm.a_max)
    a = np.minimum(np.maximum(a_idm, -lim), lim)
    dj = prm.j_max * dt
    a_jerk = np.minimum(np.maximum(a, s.ego_a - dj), s.ego_a + dj)
    return np.where(safe, a, a_jerk)


def collisions(ego_p0, ego_p1, s: PaperCState, p1: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """Swept test per car: ego and the car both inside the conflict zone of the car's lane at
    the same time during the physics step (vehicles as wide as their lane, lengths counted)."""
    off = zone_offset(s.lane, prm)
    ex = prm.zone_exit
    elo, ehi = zone_interval(ego_p0[:, None] + off, ego_p1[:, None] + off, ex)
    clo, chi = zone_interval(s.p, p1, ex)
    hit = s.alive & (np.maximum(clo, elo) < np.minimum(chi, ehi))
    return hit.any(axis=1)


def move_back(s: PaperCState, p1: np.ndarray, prm: PaperCParams):
    """Cars whose front reached the end of their road re-enter at its start (constant flow,
    Sect. 3.1), keeping speed and desired speed, behind the lane's last car if it is near the
    entry (bumper gap d0). Returns (p, moved (E, C) bool)."""
    moved = s.alive & (p1 <= road_end(prm))
    rows = np.flatnonzero(moved.any(axis=1))  # few: the pairwise part runs on these only
    if rows.size == 0:
        return p1, moved
    alive, lane, q = s.alive[rows], s.lane[rows], p1[rows]
    other = ~np.eye(p1.shape[1], dtype=bool)
    same = alive[:, None, :] & (lane[:, None, :] == lane[:, :, None]) & other
    last = np.where(same, q[:, None, :], -np.inf).max(axis=2)
    p_new = np.maximum(entry_position(prm), last + prm.car_length + prm.d0)
    p = p1.copy()
    p[rows] = np.where(moved[rows], p_new, q)
    return p, moved


def physics_step(s: PaperCState, action: np.ndarray, car: np.ndarray, prm: PaperCParams):
    """One physics step of every environment. Returns (new state, outcome (E,) int8,
    jerk penalty (E,) = (j / j_max)^2 dt / tau_max)."""
    dt = prm.dt_physics
    a = car_accelerations(s, prm)
    a_e = ego_acceleration(s, action, car, prm)
    p1, v1 = integrate(s.p, s.v, a, dt)
    p1 = np.where(s.alive, p1, s.p)
    v1 = np.where(s.alive, v1, s.v)
    ego_p1, ego_v1 = integrate(s.ego_p, s.ego_v, a_e, dt)
    hit = collisions(s.ego_p, ego_p1, s, p1, prm)
    p, moved = move_back(s, p1, prm)
    q = (a_e - s.ego_a) / dt / prm.j_max
    penalty = q * q * (dt / prm.time_limit)
    n = s.replace(
        ego_p=ego_p1,
        ego_v=ego_v1,
        ego_a=a_e,
        substep=s.substep + 1,
        p=p,
        v=v1,
        a=np.where(s.alive, a, 0.0),
        stop=np.where(moved, s.pend_stop, s.stop),
        gen=s.gen + moved,
    )
    goal = ego_p1 <= goal_position(s.bidir, prm)
    out = np.where(
        hit,
        np.int8(PaperCOutcome.COLLISION),
        np.where(goal, np.int8(PaperCOutcome.GOAL), np.int8(0)),
    ).astype(np.int8)
    return n, out, penalty


def _select(new: PaperCState, old: PaperCState, mask: np.ndarray) -> PaperCState:
    """`new` where mask (E,) else `old`, for the fields a physics step changes."""
    out = {}
    for k in _MOVING:
        a = getattr(new, k)
        out[k] = np.where(mask if a.ndim == 1 else mask[:, None], a, getattr(old, k))
    return old.replace(**out)


def decision_step(s: PaperCState, action: np.ndarray, car: np.ndarray, prm: PaperCParams):
    """All physics steps of one decision step (`car`: the car index each env's follow action
    refers to, fixed for the decision step).

    Reward (Sect. 3.2), summed over the physics steps: r_goal / r_collision at the step of the
    event (replacing that step's jerk term), -(j / j_max)^2 dt / tau_max otherwise.
    Returns (state, outcome (E,) int8, reward (E,), moved (E, C) bool: slots whose generation
    changed, so the caller draws their next pending intention).
    """
    E = s.ego_p.shape[0]
    pattern = np.asarray(prm.substep_pattern, dtype=np.int64)
    n_sub = pattern[s.steps % pattern.size]
    outcome = np.zeros(E, dtype=np.int8)
    reward = np.zeros(E)
    active = np.ones(E, dtype=bool)
    gen0 = s.gen
    for k in range(prm.max_substeps):
        active = active & (k < n_sub)
        if not active.any():
            break
        n, out, penalty = physics_step(s, action, car, prm)
        s = n if active.all() else _select(n, s, active)
        r = np.where(
            out == PaperCOutcome.GOAL,
            prm.r_goal,
            np.where(out == PaperCOutcome.COLLISION, prm.r_collision, -penalty),
        )
        reward = reward + np.where(active, r, 0.0)
        outcome = np.where(active, out, outcome)
        active = active & (out == 0)
    timeout = (outcome == 0) & (s.substep >= prm.limit_substeps)
    outcome = np.where(timeout, np.int8(PaperCOutcome.TIMEOUT), outcome).astype(np.int8)
    s = s.replace(
        steps=s.steps + 1,
        ep_return=s.ep_return + reward,
        fallback_steps=s.fallback_steps + (action == prm.fallback_action),
    )
    return s, outcome, reward, s.gen != gen0
