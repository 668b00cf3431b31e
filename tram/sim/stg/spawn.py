"""Episode reset of the STG intersection (Paper A §6.1, Paper B §5.3), vectorised over slots.

All draws come from the counter RNG (tram/sim/rng.py) keyed by (run seed, episode index), so
an episode is a function of (seed, episode) alone, whatever the batch it runs in.
"""

from __future__ import annotations

import numpy as np

from tram.sim import rng

from . import streams
from .params import STGParams
from .state import STGState

ABSENT_P = 1e3  # m, position parked in an absent slot (never read: masked everywhere)


def _scaled(u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return lo + (hi - lo) * u


def intention_thresholds(prm: STGParams) -> np.ndarray:
    """Upper edges of take way, give way (cautious takes the rest) on U[0, 1)."""
    w = np.asarray(prm.intention_weights, dtype=np.float64)
    return np.cumsum(w)[:-1] / w.sum()


def road_ranks(u: np.ndarray, lane: np.ndarray, alive: np.ndarray):
    """Rank of each alive car's uniform among the alive cars of its road (ties by slot), and the
    number of alive cars on its road; both (n, C)."""
    C = u.shape[1]
    idx = np.arange(C)
    same = alive[:, None, :] & (lane[:, None, :] == lane[:, :, None])
    uk, uj = u[:, None, :], u[:, :, None]
    before = (uk < uj) | ((uk == uj) & (idx[None, None, :] < idx[None, :, None]))
    return (same & before).sum(axis=2), same.sum(axis=2)


def reset_slots(
    s: STGState, env: np.ndarray, episodes: np.ndarray, seed: int, prm: STGParams
) -> None:
    """Start episode `episodes[k]` in batch slot `env[k]`, in place.

    N uniform in [n_cars_min, n_cars_max]; ego's distance p0 in [10, 55] m and speed v0 in
    [10, 30] m/s (Paper B §5.3: "all agents"); per car its road (the double crossing: the
    second with probability p_second_road), its distance p0 in [10, 55] m to its crossing point
    (uniform, the cars of a road at least lane_distance apart: ranked uniforms plus a fixed
    spacing), its speed v0 in [10, 30] m/s, which is also its set speed, and its intention.
    Slots are ordered by initial distance, nearest first, so "car 1" is the nearest at start.
    """
    if env.size == 0:
        return
    C, n = prm.n_obs_cars, env.size
    key = rng.episode_key(seed, episodes)
    kc = key[:, None]
    j = np.broadcast_to(np.arange(C), (n, C))
    span_n = prm.n_cars_max - prm.n_cars_min + 1
    u_n = rng.uniform(key, streams.T_A_NCARS, 0, 0)
    n_cars = prm.n_cars_min + np.minimum((u_n * span_n).astype(np.int64), span_n - 1)
    alive = j < n_cars[:, None]
    if prm.crossings == 2:
        lane = (rng.uniform(kc, streams.T_A_CAR_ROAD, j, 0) < prm.p_second_road).astype(np.int64)
    else:
        lane = np.zeros((n, C), dtype=np.int64)
    u = rng.uniform(kc, streams.T_A_CAR_P, j, 0)
    rank, on_road = road_ranks(u, lane, alive)
    span = (prm.car_p_max - prm.car_p_min) - (on_road - 1) * prm.lane_distance
    p0 = prm.car_p_min + u * span + rank * prm.lane_distance
    v0 = _scaled(rng.uniform(kc, streams.T_A_CAR_V, j, 0), prm.car_v_min, prm.car_v_max)
    u_i = rng.uniform(kc, streams.T_A_INTENTION, j, 0)
    intention = (u_i[..., None] >= intention_thresholds(prm)).sum(axis=-1).astype(np.int8)
    # slot order: nearest to its crossing point first (ties by slot), absent slots last
    order = np.argsort(np.where(alive, p0, np.inf), axis=1, kind="stable")
    take = lambda a: np.take_along_axis(a, order, axis=1)
    p0, lane, v0, intention = take(p0), take(lane), take(v0), take(intention)

    ego_p = _scaled(rng.uniform(key, streams.T_A_EGO_P, 0, 0), prm.ego_p_min, prm.ego_p_max)
    ego_v = _scaled(rng.uniform(key, streams.T_A_EGO_V, 0, 0), prm.ego_v_min, prm.ego_v_max)
    if prm.ego_room_to_stop:
        ego_p = ego_p + ego_v * ego_v / (2.0 * prm.a_max)
    s.ego_p[env], s.ego_v[env] = ego_p, ego_v
    s.ego_a[env] = 0.0
    s.substep[env] = 0
    s.steps[env] = 0
    s.ep_index[env] = episodes
    s.ep_key[env] = key
    s.ep_return[env] = 0.0
    s.invalid_actions[env] = 0
    s.alive[env] = alive
    s.lane[env] = np.where(alive, lane, 0)
    s.p[env] = np.where(alive, p0, ABSENT_P)
    s.v[env] = np.where(alive, v0, 0.0)
    s.a[env] = 0.0
    s.v_set[env] = np.where(alive, v0, 0.0)
    s.intention[env] = np.where(alive, intention, 0).astype(np.int8)
