"""Episode reset of the Paper C intersection (Sect. 3.1, Table 1), vectorised over slots.

All draws come from the counter RNG (tram/sim/rng.py) keyed by (run seed, episode index), so
an episode does not depend on the batch it runs in.
"""

from __future__ import annotations

import numpy as np

from tram.sim import rng

from . import streams
from .params import PaperCParams
from .state import PaperCState

ABSENT_P = 1e3  # m, position parked in an absent slot (never read: masked everywhere)


def _scaled(u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return lo + (hi - lo) * u


def draw_stop(key: np.ndarray, slot: np.ndarray, gen: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """Whether car (slot, gen) stops at the intersection: probability p_stop (Sect. 3.1)."""
    return rng.uniform(key, streams.T_C_STOP, slot, gen) < prm.p_stop


def draw_pending(s: PaperCState, env: np.ndarray, slot: np.ndarray, prm: PaperCParams) -> None:
    """Pre-draw the stop intention of generation gen + 1 of the given (env, slot), in place."""
    if env.size == 0:
        return
    g = s.gen[env, slot] + 1
    fresh = draw_stop(s.ep_key[env], slot, g, prm)
    s.pend_stop[env, slot] = fresh if prm.redraw_stop_on_respawn else s.stop[env, slot]


def lane_ranks(u: np.ndarray, lane: np.ndarray, alive: np.ndarray):
    """Rank of each alive car's uniform among the alive cars of its lane (ties by slot), and
    the number of alive cars in its lane; both (n, C)."""
    C = u.shape[1]
    idx = np.arange(C)
    same = alive[:, None, :] & (lane[:, None, :] == lane[:, :, None])
    uk, uj = u[:, None, :], u[:, :, None]
    before = (uk < uj) | ((uk == uj) & (idx[None, None, :] < idx[None, :, None]))
    return (same & before).sum(axis=2), same.sum(axis=2)


def reset_slots(
    s: PaperCState, env: np.ndarray, episodes: np.ndarray, seed: int, prm: PaperCParams
) -> None:
    """Start episode `episodes[k]` in batch slot `env[k]`, in place.

    Crossing type, N, ego's distance p_e^c in [50, 60] m at 10 m/s, and per car its lane, its
    distance p_o^c in [10, 55] m (uniform, cars of a lane at least car_length + d0 apart: ranked
    uniforms plus fixed spacing), desired speed in [8, 12] m/s (or ood_speed) which is also its
    initial speed, and its stop intention. Slots are then ordered by initial p_o^c, nearest
    first, so "car 1" is the nearest car at the start.
    """
    if env.size == 0:
        return
    C, n, W = prm.n_obs_cars, env.size, prm.lane_width
    key = rng.episode_key(seed, episodes)
    kc = key[:, None]
    j = np.broadcast_to(np.arange(C), (n, C))
    bidir = rng.uniform(key, streams.T_C_SCENARIO, 0, 0) < prm.p_bidirectional
    span_n = prm.n_cars_max - prm.n_cars_min + 1
    u_n = rng.uniform(key, streams.T_C_NCARS, 0, 0)
    n_cars = prm.n_cars_min + np.minimum((u_n * span_n).astype(np.int64), span_n - 1)
    alive = j < n_cars[:, None]
    bottom = rng.uniform(kc, streams.T_C_LANE, j, 0) < prm.p_lane_bottom
    lane = (bidir[:, None] & bottom).astype(np.int64)
    u = rng.uniform(kc, streams.T_C_CAR_P, j, 0)
    rank, in_lane = lane_ranks(u, lane, alive)
    spacing = prm.car_length + prm.d0
    span = (prm.car_p_max - prm.car_p_min) - (in_lane - 1) * spacing
    p_c = prm.car_p_min + u * span + rank * spacing
    if prm.ood_speed is None:
        vdes = _scaled(
            rng.uniform(kc, streams.T_C_VDES, j, 0), prm.v_desired_min, prm.v_desired_max
        )
    else:
        vdes = np.full((n, C), prm.ood_speed)
    stop = draw_stop(kc, j, np.zeros((n, C), dtype=np.int64), prm)
    # slot order: nearest crossing point first, absent slots last
    order = np.argsort(np.where(alive, p_c, np.inf), axis=1, kind="stable")
    take = lambda a: np.take_along_axis(a, order, axis=1)
    p_c, lane, vdes, stop = take(p_c), take(lane), take(vdes), take(stop)
    ego_pc = _scaled(rng.uniform(key, streams.T_C_EGO_P, 0, 0), prm.ego_p_min, prm.ego_p_max)

    s.ego_p[env] = ego_pc - 0.5 * W
    s.ego_v[env] = prm.ego_v0
    s.ego_a[env] = 0.0
    s.substep[env] = 0
    s.steps[env] = 0
    s.ep_index[env] = episodes
    s.ep_key[env] = key
    s.ep_return[env] = 0.0
    s.bidir[env] = bidir
    s.fallback_steps[env] = 0
    s.alive[env] = alive
    s.lane[env] = np.where(alive, lane, 0)
    s.p[env] = np.where(alive, p_c - 0.5 * W, ABSENT_P)
    s.v[env] = np.where(alive, vdes, 0.0)
    s.a[env] = 0.0
    s.vdes[env] = np.where(alive, vdes, 1.0)
    s.stop[env] = alive & stop
    s.gen[env] = 0
    draw_pending(s, np.repeat(env, C), np.tile(np.arange(C), n), prm)
