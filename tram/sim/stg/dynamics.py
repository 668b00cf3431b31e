"""Vectorised physics of the STG intersection (numpy; batch axis E, car axis C).

One decision step is `substeps` physics steps of dt_physics. In each, every vehicle's
acceleration comes from the controller of eqs. A.1-A.4 (tram.control): the cars' from their
set speed, the car ahead on their road and their intention (Paper A §6.1, Paper B §4.3), ego's
from the chosen short-term goal (Paper A §3.2); then integration (eq. D.7's trapezoid, speeds
floored at 0), the swept overlap test at each crossing and the goal test. An environment
freezes at its first terminal event inside the decision step (its remaining physics steps have
dt = 0); the reward of Paper A §6.2 is given per decision.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tram.control import (
    NO_REQUEST,
    SlidingModeParams,
    arbitrate,
    keep_distance,
    keep_speed,
    limit,
    sliding_mode,
    stop_at,
)
from tram.sim.kinematics import integrate, zone_interval

from .outcomes import STGOutcome
from .params import STGParams
from .state import CAUTIOUS, TAKE_WAY, STGState

KEEP_SPEED, STOP, FOLLOW_FIRST = 0, 1, 2  # alpha_1, alpha_2, alpha_3 (car 1) ... (§6.1)


def ego_to_crossing(ego_p: np.ndarray, lane: np.ndarray, prm: STGParams) -> np.ndarray:
    """Ego's distance to go to the crossing point of each car's road, (E, C)."""
    return ego_p[:, None] + lane * prm.d_cross


def visible_cars(s: STGState, prm: STGParams) -> np.ndarray:
    """Cars that are there for ego (observed, and valid targets of alpha_3..): alive and
    within the sight range p_max of their crossing point, (E, C)."""
    return s.alive & (np.abs(s.p) <= prm.sight_range)


def lane_leaders(p: np.ndarray, alive: np.ndarray, lane: np.ndarray):
    """The car ahead of each car on its road: the nearest alive one with a smaller distance
    to go (at equal distances the lower slot is ahead). Found once per decision step (cars
    keep their order on a road within 0.2 s), its position and speed read at every physics
    step with `gather`. Returns (lead, has_lead (E, C) bool); `lead` is (C, E), the index of
    car [e, i]'s leader in the column-major ravel of an (E, C) array."""
    E, C = p.shape
    lane_varies = bool((lane != lane[:, :1]).any())
    best = np.full((E, C), -np.inf, order="F")  # column-major as the state (state.py)
    lead = np.zeros((E, C), dtype=np.int64, order="F")
    has = np.zeros((E, C), dtype=bool, order="F")
    ahead = np.empty((E, C), dtype=bool, order="F")
    for k in range(C):  # candidate leader k of every car i at once (C is at most 15)
        pk = p[:, k : k + 1]
        ahead[:, :k] = pk < p[:, :k]  # cars of lower slots: strictly nearer
        ahead[:, k] = False
        ahead[:, k + 1 :] = pk <= p[:, k + 1 :]  # higher slots: also at equal distance
        better = ahead & alive[:, k : k + 1] & (pk > best)
        if lane_varies:
            better &= lane[:, k : k + 1] == lane
        best = np.where(better, pk, best)
        lead = np.where(better, k, lead)
        has |= better
    return (lead * E + np.arange(E)[:, None]).T, has & alive


def gather(x: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """x (E, C) at each car's leader (`lane_leaders`), column-major like the state."""
    return x.ravel(order="F").take(lead).T


class Traffic(NamedTuple):
    """What the cars' controllers hold fixed over one decision step (`traffic`)."""

    lead: np.ndarray  # (C, E) int, each car's leader on its road (lane_leaders)
    no_lead: np.ndarray  # (E, C), 0 where a car has a leader, +inf where not (A.4 ignores it)
    v_floor: np.ndarray  # (E, C) m/s, a cautious car's lowest speed; -inf for the others
    yields: np.ndarray  # (E, C) bool, give way or cautious (alive)
    offset: np.ndarray  # (E, C) m, its crossing point's distance past the first: lane * d_cross


def traffic(s: STGState, prm: STGParams) -> Traffic:
    """The cars' per-decision constants: leaders (found once per decision step: cars keep
    their order on a road within one), and their intentions' parameters."""
    lead, has_lead = lane_leaders(s.p, s.alive, s.lane)
    return Traffic(
        lead=lead,
        no_lead=np.where(has_lead, 0.0, NO_REQUEST),
        v_floor=np.where(s.intention == CAUTIOUS, prm.cautious_ratio * s.v_set, -np.inf),
        yields=s.alive & (s.intention != TAKE_WAY),
        offset=s.lane * prm.d_cross,
    )


def car_accelerations(
    s: STGState, tr: Traffic, prm: STGParams, ctl: SlidingModeParams
) -> np.ndarray:
    """Accelerations of the surrounding cars, (E, C): eq. A.4 over keep set speed (A.1, its
    own set speed), keep lane_distance to the car ahead on its road (A.2), and, while ego has
    not passed its crossing and the car is before the start of the intersection, its
    intention's request: take way none; give way stop at the start of the intersection (A.2
    with v^t = 0); cautious the same but never below cautious_ratio of its set speed (the
    larger of the stop request and A.1 towards that speed), so it slows but does not stop."""
    c1, c2, mu, phi = ctl.c1, ctl.c2, ctl.mu, ctl.phi
    delta = prm.start_distance
    a_p = keep_speed(s.v, s.v_set, ctl.K)
    p_lead, v_lead = gather(s.p, tr.lead), gather(s.v, tr.lead)
    a_lead = sliding_mode(p_lead + prm.lane_distance - s.p, v_lead - s.v, c1, c2, mu, phi)
    a_stop = sliding_mode(delta - s.p, -s.v, c1, c2, mu, phi)
    a_yield = np.maximum(a_stop, keep_speed(s.v, tr.v_floor, ctl.K))  # -inf: not cautious
    ego_before = s.ego_p[:, None] + tr.offset > -prm.collision_half
    yielding = tr.yields & (s.p > delta) & ego_before
    a = arbitrate(a_p, a_lead + tr.no_lead, np.where(yielding, a_yield, NO_REQUEST))
    return np.where(s.alive, limit(a, ctl.a_max), 0.0)


def stop_line(ego_p: np.ndarray, prm: STGParams) -> tuple[np.ndarray, np.ndarray]:
    """alpha_2's target (§3.2, "stops the car at the next intersection"): ego's distance to go
    to the crossing point of the next intersection whose start it has not passed, and whether
    there is one, (E,)."""
    delta = prm.start_distance
    pe = ego_p
    if prm.crossings == 2:
        pe = np.where(ego_p > delta, ego_p, ego_p + prm.d_cross)
    return pe, pe > delta


def ego_acceleration(
    s: STGState,
    action: np.ndarray,
    follow: np.ndarray,
    car: np.ndarray,
    target_offset: np.ndarray,
    prm: STGParams,
    ctl: SlidingModeParams,
) -> np.ndarray:
    """Ego's acceleration for one physics step under its short-term goal (§3.2, §6.1):
    alpha_1 A.1 towards v_max; alpha_2 A.4 with the stop line as target (v^t = 0; A.1 once no
    intersection start is ahead); alpha_{3+j} A.4 keeping follow_distance to car j (`follow`:
    a valid choice; `car`: its slot; `target_offset`: its crossing's distance past the first).
    Limited to ±a_max. The same arithmetic as `predicted_accelerations`."""
    rows = np.arange(action.shape[0])
    pe_stop, has_stop = stop_line(s.ego_p, prm)
    stop = (action == STOP) & has_stop
    x1 = np.where(
        follow,
        s.p[rows, car] + prm.follow_distance - (s.ego_p + target_offset),
        prm.start_distance - pe_stop,
    )
    x2 = np.where(follow, s.v[rows, car], 0.0) - s.ego_v
    a_sm = sliding_mode(x1, x2, ctl.c1, ctl.c2, ctl.mu, ctl.phi)
    a_p = keep_speed(s.ego_v, prm.v_max, ctl.K)
    return limit(arbitrate(np.where(follow | stop, a_sm, NO_REQUEST), a_p), ctl.a_max)


def predicted_accelerations(
    s: STGState, visible: np.ndarray, prm: STGParams, ctl: SlidingModeParams
) -> np.ndarray:
    """a_{t+1}^{e,A} of eq. A.5: the acceleration the controller would apply on the next
    physics step under each of the n_actions actions, (E, 2 + C). A car that is not there
    gets what its action runs instead (alpha_1, see `decision_step`)."""
    E, C = s.p.shape
    out = np.empty((E, 2 + C))
    a_keep = limit(keep_speed(s.ego_v, prm.v_max, ctl.K), ctl.a_max)
    pe_stop, has_stop = stop_line(s.ego_p, prm)
    a_stop = stop_at(pe_stop, s.ego_v, prm.start_distance, prm.v_max, ctl)
    a_follow = keep_distance(
        ego_to_crossing(s.ego_p, s.lane, prm),
        s.ego_v[:, None],
        s.p,
        s.v,
        prm.follow_distance,
        prm.v_max,
        ctl,
    )
    out[:, KEEP_SPEED] = a_keep
    out[:, STOP] = np.where(has_stop, a_stop, a_keep)
    out[:, FOLLOW_FIRST:] = np.where(visible, a_follow, a_keep[:, None])
    return out


def collisions(
    ego_p0: np.ndarray,
    ego_p1: np.ndarray,
    s: STGState,
    p1: np.ndarray,
    offset: np.ndarray,
    prm: STGParams,
) -> np.ndarray:
    """Swept test per car: ego's and the car's centres both within collision_half of their
    crossing point at the same time during the physics step (the 2 m x 4 m rectangles overlap
    at a right-angle crossing), (E,). The swept intervals are computed only for the pairs
    whose both paths of the step touch the zone (distances to go only decrease)."""
    h = prm.collision_half
    pe0, pe1 = ego_p0[:, None] + offset, ego_p1[:, None] + offset
    near = s.alive & (p1 < h) & (s.p > -h) & (pe1 < h) & (pe0 > -h)
    hit = np.zeros(ego_p0.shape[0], dtype=bool)
    if not near.any():
        return hit
    e, j = np.nonzero(near)
    elo, ehi = zone_interval(pe0[e, j] - h, pe1[e, j] - h, -2.0 * h)
    clo, chi = zone_interval(s.p[e, j] - h, p1[e, j] - h, -2.0 * h)
    hit[e[np.maximum(clo, elo) < np.minimum(chi, ehi)]] = True
    return hit


def physics_step(
    s: STGState,
    action: np.ndarray,
    follow: np.ndarray,
    car: np.ndarray,
    target_offset: np.ndarray,
    tr: Traffic,
    active: np.ndarray,
    prm: STGParams,
    ctl: SlidingModeParams,
) -> tuple[STGState, np.ndarray]:
    """One physics step of the `active` environments (the others keep their state).
    Returns (new state, outcome (E,) int8: SUCCESS, COLLISION or NONE)."""
    a_c = car_accelerations(s, tr, prm, ctl)
    a_e = ego_acceleration(s, action, follow, car, target_offset, prm, ctl)
    every = bool(active.all())  # the common case: no environment has finished yet
    dt = prm.dt_physics if every else np.where(active, prm.dt_physics, 0.0)
    ego_p1, ego_v1 = integrate(s.ego_p, s.ego_v, a_e, dt)
    p1, v1 = integrate(s.p, s.v, a_c, dt if every else dt[:, None])
    out = step_outcome(s, ego_p1, p1, active, tr, prm)
    n = s.replace(
        ego_p=ego_p1,
        ego_v=ego_v1,
        ego_a=a_e if every else np.where(active, a_e, s.ego_a),
        substep=s.substep + active,
        p=p1,
        v=v1,
        a=a_c if every else np.where(active[:, None], a_c, s.a),
    )
    return n, out


def step_outcome(
    s: STGState,
    ego_p1: np.ndarray,
    p1: np.ndarray,
    active: np.ndarray,
    tr: Traffic,
    prm: STGParams,
) -> np.ndarray:
    """Each active environment's outcome of the step from `s` to ego at ego_p1 and the cars at
    p1: COLLISION, else SUCCESS once ego is past the goal, else NONE ((E,) int8)."""
    hit = active & collisions(s.ego_p, ego_p1, s, p1, tr.offset, prm)
    goal = active & (ego_p1 <= prm.goal_position)
    out = np.where(hit, np.int8(STGOutcome.COLLISION), np.int8(0))
    out[goal & ~hit] = STGOutcome.SUCCESS
    return out


class Decoded(NamedTuple):
    """A decision's actions as the controllers take them (`decode_actions`), each (E,)."""

    car: np.ndarray  # the slot alpha_{3+j} names (clipped into range for the other actions)
    invalid: np.ndarray  # bool: keep distance to a car that is not there (`visible`)
    follow: np.ndarray  # bool: a valid keep-distance action
    act: np.ndarray  # the action run: an invalid one runs alpha_1, keep set speed
    target_offset: np.ndarray  # m, the followed car's crossing point past the first


def decode_actions(s: STGState, action: np.ndarray, visible: np.ndarray, prm: STGParams) -> Decoded:
    """Which car each action follows and whether it is there (Paper A §6.2, Paper B §5.2)."""
    rows = np.arange(action.shape[0])
    car = np.clip(action - FOLLOW_FIRST, 0, s.p.shape[1] - 1)
    invalid = (action >= FOLLOW_FIRST) & ~visible[rows, car]
    return Decoded(
        car=car,
        invalid=invalid,
        follow=(action >= FOLLOW_FIRST) & ~invalid,
        act=np.where(invalid, KEEP_SPEED, action),
        target_offset=s.lane[rows, car] * prm.d_cross,
    )


def decision_step(
    s: STGState, action: np.ndarray, visible: np.ndarray, prm: STGParams, ctl: SlidingModeParams
) -> tuple[STGState, np.ndarray, np.ndarray, np.ndarray]:
    """One decision step: `action` (E,) held for `substeps` physics steps.

    Invalid actions (Paper A §6.2, Paper B §5.2): alpha_{3+j} for a car j that is not there
    (`visible` at the decision) runs alpha_1, keep set speed; with invalid_action "penalty"
    (Paper A) it also costs r_invalid = -1, with "mask" (Paper B: the agent Q-masks with
    info["action_mask"]) nothing.
    Reward (Paper A §6.2): 1 - tau / tau_m on success, r_collision, r_timeout, else the
    comfort term -(j / j_max)^2 dtau / tau_m with dtau the decision period and j the change
    of ego's acceleration over the decision divided by dtau; plus r_invalid.
    Returns (state, outcome (E,) int8, reward (E,), invalid (E,) bool).
    """
    E = s.p.shape[0]
    car, invalid, follow, act, target_offset = decode_actions(s, action, visible, prm)
    tr = traffic(s, prm)
    a_start = s.ego_a
    outcome = np.zeros(E, dtype=np.int8)
    active = np.ones(E, dtype=bool)
    for _ in range(prm.substeps):
        s, out = physics_step(s, act, follow, car, target_offset, tr, active, prm, ctl)
        outcome = np.where(active, out, outcome)
        active = active & (out == 0)
        if not active.any():
            break
    timeout = (outcome == 0) & (s.substep >= prm.limit_substeps)
    outcome = np.where(timeout, np.int8(STGOutcome.TIMEOUT), outcome).astype(np.int8)
    dtau = prm.decision_period
    q = (s.ego_a - a_start) * (1.0 / (dtau * prm.j_max))
    tau = s.substep * prm.dt_physics
    reward = np.select(
        [
            outcome == STGOutcome.SUCCESS,
            outcome == STGOutcome.COLLISION,
            outcome == STGOutcome.TIMEOUT,
        ],
        [1.0 - tau * (1.0 / prm.time_limit), prm.r_collision, prm.r_timeout],
        -(q * q) * (dtau / prm.time_limit),
    )
    if prm.invalid_action == "penalty":
        reward = reward + np.where(invalid, prm.r_invalid, 0.0)
    s = s.replace(
        steps=s.steps + 1,
        ep_return=s.ep_return + reward,
        invalid_actions=s.invalid_actions + invalid,
    )
    return s, outcome, reward, invalid
