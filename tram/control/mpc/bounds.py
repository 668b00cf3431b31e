"""The collision-avoidance constraints of problem B.5 (B.5d) per action, as position bounds.

Paper B §4.1: the constraints from the other cars are not convex (ego passes a crossing
either before or after a car), so the high-level action decides which side each car gets;
this module turns the action and the cars' arrays into per-step bounds lo_k <= p_k <= hi_k
on ego's travelled distance p_k of x_1..x_N (p_0 = 0: ego now), arrays of shape (E, N).

Inputs are the STG simulator's arrays (tram/sim/stg, positions as distances to go, positive
before the crossing point), per car slot j of (E, C):
  ego_cross[e, j]  ego's distance to go to car j's crossing point (p_ego^cross,j of B.4), so
                   that crossing point lies at p = ego_cross in the plan's frame;
  car_p[e, j]      car j's distance to go to its crossing point;
  car_v[e, j]      its speed;
  present[e, j]    car j is there (alive and seen).
Prediction (§4.1): constant velocity, car_p - car_v t_k at t_k = k dt, k = 0..N. A car is
"in the intersection" at step k while |car_p - car_v t_k| <= zone.

Kinds (the per-car rule; bound_rule "extreme" is B.6 / B.7 as printed):
  TAKE_WAY   (B.6)  for every car and every step k in 1..N at which it is in the
                    intersection: p_k >= ego_cross_j + delta (ego has cleared its crossing).
  GIVE_WAY   (B.7)  for every car that is in the intersection at some k in 0..N, whose
                    crossing ego has not cleared (ego_cross_j > -delta): p_k <= ego_cross_j -
                    delta at every step k until it has left (car_p - car_v t_k >= -zone).
  FOLLOW j   (§4.1 "Following an obstacle")  p_k <= max(ego_cross_j - delta, ego_cross_j -
                    (car_p_j - car_v_j t_k) - follow_distance): wait before car j's crossing,
                    and behind car j projected onto ego's path once it is through; every other
                    car i gets TAKE_WAY's bound if its crossing comes first (ego_cross_i <
                    ego_cross_j), GIVE_WAY's if later, and at the same crossing GIVE_WAY's if
                    it is ahead of car j (nearer its crossing; the lower slot at a tie) and
                    TAKE_WAY's if behind. Following a car that is not there builds what
                    keep set speed builds (the simulator runs alpha_1 for it).
  STOP              p_k <= stop_line for all k (stop at the start of the intersection).
  FREE              no position bound (keep the reference speed).
"""

from __future__ import annotations

import numpy as np

from .params import MPCParams

FREE, TAKE_WAY, GIVE_WAY, STOP, FOLLOW = 0, 1, 2, 3, 4
KIND_NAMES = ("free", "take_way", "give_way", "stop", "follow")


def stg_action_kinds(action: np.ndarray, prm: MPCParams) -> tuple[np.ndarray, np.ndarray]:
    """The STG actions (Paper A §6.1: 0 keep set speed, 1 stop in front of the intersection,
    2 + j keep distance to car j + 1) as (kind, target) (E,) ints: keep set speed ->
    prm.keep_speed_kind, stop -> prm.stop_kind, 2 + j -> FOLLOW car slot j."""
    action = np.asarray(action, dtype=np.int64)
    keep = TAKE_WAY if prm.keep_speed_kind == "take_way" else FREE
    stop = GIVE_WAY if prm.stop_kind == "give_way" else STOP
    kind = np.select([action == 0, action == 1], [keep, stop], FOLLOW)
    return kind.astype(np.int64), np.maximum(action - 2, 0)


def predicted(car_p: np.ndarray, car_v: np.ndarray, prm: MPCParams) -> np.ndarray:
    """Constant-velocity prediction (§4.1): distances to go at k = 0..N, (E, C, N + 1)."""
    t = np.concatenate([[0.0], prm.times])
    return car_p[..., None] - car_v[..., None] * t


def _swept_inside(pred: np.ndarray, zone: float) -> np.ndarray:
    """(E, C, N + 1): the car is in the zone at some time of [t_k, t_{k+1}] (distances to go
    decrease linearly between grid times; t_{N+1} extrapolated at constant velocity)."""
    nxt = np.concatenate([pred[..., 1:], 2 * pred[..., -1:] - pred[..., -2:-1]], axis=-1)
    return (nxt <= zone) & (pred >= -zone)


def take_way_bounds(ego_cross, pred, present, prm: MPCParams) -> np.ndarray:
    """Per car, B.6's lower bound at the steps 1..N it is in the intersection (zone_test
    "swept": in it at any time of [t_{k-1}, t_{k+1}]), (E, C, N)."""
    if prm.zone_test == "swept":
        during = _swept_inside(pred, prm.zone)  # [t_k, t_{k+1}], k = 0..N
        inside = present[..., None] & (during[..., :-1] | during[..., 1:])
    else:
        inside = present[..., None] & (np.abs(pred[..., 1:]) <= prm.zone)
    return np.where(inside, ego_cross[..., None] + prm.delta, -np.inf)


def give_way_bounds(ego_cross, pred, present, prm: MPCParams) -> np.ndarray:
    """Per car, B.7's upper bound until it has left the intersection (zone_test "swept":
    through the first step after its last time in it), for a car that is in it within the
    horizon and whose crossing ego has not cleared, (E, C, N)."""
    inside = np.abs(pred) <= prm.zone
    if prm.zone_test == "swept":
        inside = inside | _swept_inside(pred, prm.zone)
        not_left = pred[..., :-1] >= -prm.zone  # at t_{k-1}: bound p_k, k = 1..N
    else:
        not_left = pred[..., 1:] >= -prm.zone
    reaches = present & inside.any(axis=-1) & (ego_cross > -prm.delta)
    waiting = reaches[..., None] & not_left
    return np.where(waiting, ego_cross[..., None] - prm.delta, np.inf)


def _extreme(per_car: np.ndarray, upper: bool) -> np.ndarray:
    """B.6 / B.7 as printed: the farthest (take way) / nearest (give way) crossing of all
    the cars that impose a bound, at every step at which any of them does, (E, N)."""
    on = np.isfinite(per_car)
    if upper:
        value = np.where(on, per_car, np.inf).min(axis=(1, 2))
        return np.where(on.any(axis=1), value[:, None], np.inf)
    value = np.where(on, per_car, -np.inf).max(axis=(1, 2))
    return np.where(on.any(axis=1), value[:, None], -np.inf)


def build_bounds(
    kind: np.ndarray,
    target: np.ndarray,
    ego_cross: np.ndarray,
    car_p: np.ndarray,
    car_v: np.ndarray,
    present: np.ndarray,
    prm: MPCParams,
    stop_line: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Position bounds (lo, hi), each (E, N), of x_1..x_N for the actions (kind, target)
    (E,) (see the module docstring; `stg_action_kinds` maps the STG actions). Car arrays
    (E, C); stop_line (E,) ego's distance to go to where STOP stops (nan: none). +-inf where
    a step has no bound."""
    kind = np.asarray(kind, dtype=np.int64)
    target = np.asarray(target, dtype=np.int64)
    ego_cross = np.asarray(ego_cross, dtype=np.float64)
    car_p = np.asarray(car_p, dtype=np.float64)
    present = np.asarray(present, dtype=bool)
    E, C = car_p.shape
    n = prm.horizon
    rows = np.arange(E)
    pred = predicted(car_p, np.asarray(car_v, dtype=np.float64), prm)
    tw = take_way_bounds(ego_cross, pred, present, prm)
    gw = give_way_bounds(ego_cross, pred, present, prm)
    # following a car that is not there: what keep set speed builds
    tgt = np.clip(target, 0, C - 1)
    keep = stg_action_kinds(np.zeros(1, dtype=np.int64), prm)[0][0]
    kind = np.where((kind == FOLLOW) & ~present[rows, tgt], keep, kind)

    lo = np.full((E, n), -np.inf)
    hi = np.full((E, n), np.inf)
    if prm.bound_rule == "extreme":
        take, give = _extreme(tw, upper=False), _extreme(gw, upper=True)
    else:
        take, give = tw.max(axis=1), gw.min(axis=1)
    lo = np.where((kind == TAKE_WAY)[:, None], take, lo)
    hi = np.where((kind == GIVE_WAY)[:, None], give, hi)
    if stop_line is not None:
        line = np.where(np.isnan(stop_line), np.inf, stop_line)
        hi = np.where((kind == STOP)[:, None], line[:, None], hi)

    # follow car j: the car's own bound, and each other car's side (§4.1's three cases)
    c_j = ego_cross[rows, tgt][:, None]
    p_j = car_p[rows, tgt][:, None]
    behind_j = c_j - pred[rows, tgt][:, 1:] - prm.follow_distance
    own = np.maximum(c_j - prm.delta, behind_j)
    slot = np.arange(C)[None, :]
    same = np.isclose(ego_cross, c_j)
    ahead_of_j = (car_p < p_j) | ((car_p == p_j) & (slot < tgt[:, None]))
    give_side = (ego_cross > c_j) & ~same | same & ahead_of_j
    take_side = (ego_cross < c_j) & ~same | same & ~ahead_of_j
    others = slot != tgt[:, None]
    f_lo = np.where((others & take_side)[..., None], tw, -np.inf).max(axis=1)
    f_hi = np.minimum(np.where((others & give_side)[..., None], gw, np.inf).min(axis=1), own)
    follow = (kind == FOLLOW)[:, None]
    lo = np.where(follow, f_lo, lo)
    hi = np.where(follow, f_hi, hi)
    return lo, hi
