"""Episode reset and car spawning (Paper D, section 4.1), vectorised over a subset of slots.

All draws come from the counter RNG (rng.py) keyed by (run seed, episode index), so an
episode's cars and ego start do not depend on the batch it runs in.
"""

from __future__ import annotations

import numpy as np

from tram.sim import rng

from . import streams
from .params import IntersectionParams
from .state import SimState


def _scaled(u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return lo + (hi - lo) * u


def draw_car(key: np.ndarray, slot: np.ndarray, gen: np.ndarray, prm: IntersectionParams):
    """Initial speed, desired speed, alpha_b and intention of car (slot, gen); Table 2 ranges."""
    v0 = _scaled(rng.uniform(key, streams.T_V0, slot, gen), prm.v0_min, prm.v0_max)
    vdes = _scaled(
        rng.uniform(key, streams.T_VDES, slot, gen), prm.v_desired_min, prm.v_desired_max
    )
    ab = _scaled(rng.uniform(key, streams.T_ALPHA_B, slot, gen), prm.alpha_b_min, prm.alpha_b_max)
    yld = rng.uniform(key, streams.T_YIELD, slot, gen) < prm.p_yield
    return v0, vdes, ab, yld


def draw_delay(
    key: np.ndarray, slot: np.ndarray, gen: np.ndarray, prm: IntersectionParams
) -> np.ndarray:
    """Respawn delay (s) before generation `gen` of `slot` enters at p_lim."""
    return _scaled(
        rng.uniform(key, streams.T_DELAY, slot, gen), prm.respawn_delay_min, prm.respawn_delay_max
    )


def draw_entry(
    key: np.ndarray, slot: np.ndarray, gen: np.ndarray, prm: IntersectionParams
) -> np.ndarray:
    """Entry position of generation `gen` >= 1 of `slot` for respawn_position = "uniform": a new
    p_n^0 uniform in [p_spawn_min, p_lim] (sec. 4.1). Tag T_INIT_P at gen >= 1 (the initial
    positions use gen 0)."""
    return _scaled(rng.uniform(key, streams.T_INIT_P, slot, gen), prm.p_spawn_min, prm.p_lim)


def draw_pending(s: SimState, env: np.ndarray, slot: np.ndarray, prm: IntersectionParams) -> None:
    """Pre-draw generation gen+1 for the given (env, slot) pairs, in place."""
    if env.size == 0:
        return
    key = s.ep_key[env]
    g = s.gen[env, slot] + 1
    v0, vdes, ab, yld = draw_car(key, slot, g, prm)
    s.pend_delay[env, slot] = draw_delay(key, slot, g, prm)
    s.pend_v[env, slot] = v0
    s.pend_vdes[env, slot] = vdes
    s.pend_ab[env, slot] = ab
    s.pend_yld[env, slot] = yld
    s.pend_p[env, slot] = draw_entry(key, slot, g, prm)


def initial_positions(key: np.ndarray, prm: IntersectionParams) -> np.ndarray:
    """Initial car positions (n, C), nearest first: uniform in [p_spawn_min, p_lim] with front
    bumpers at least car_length + d0 apart (sorted uniforms plus fixed spacing)."""
    C = prm.n_cars
    j = np.arange(C)
    spacing = prm.car_length + prm.d0
    span = prm.p_lim - prm.p_spawn_min - (C - 1) * spacing
    x = np.sort(rng.uniform(key[:, None], streams.T_INIT_P, j[None, :], 0) * span, axis=1)
    return prm.p_spawn_min + x + j * spacing


def reset_slots(
    s: SimState, env: np.ndarray, episodes: np.ndarray, seed: int, prm: IntersectionParams
) -> None:
    """Start episode `episodes[k]` in batch slot `env[k]`, in place.

    Conflict spawning (sec. 4.1): one initial car is drawn as the conflict car and ego's start
    distance is v_ego0 * (p_c / v_c), its constant-velocity time to intersection, clipped to
    [ego_start_min, ego_start_max].
    """
    if env.size == 0:
        return
    C = prm.n_cars
    n = env.size
    key = rng.episode_key(seed, episodes)
    j = np.broadcast_to(np.arange(C), (n, C))
    g0 = np.zeros((n, C), dtype=np.int64)
    p = initial_positions(key, prm)
    v0, vdes, ab, yld = draw_car(key[:, None], j, g0, prm)
    c = np.minimum((rng.uniform(key, streams.T_CONFLICT, 0, 0) * C).astype(np.int64), C - 1)
    rows = np.arange(n)
    tti = p[rows, c] / v0[rows, c]
    overtaker = np.zeros((n, C), dtype=bool)
    if prm.overtake:
        overtaker[rows, c] = True
        yld = yld & ~overtaker  # the overtaking car drives through: ground truth "take way"
    s.ego_p[env] = np.clip(prm.ego_v0 * tti, prm.ego_start_min, prm.ego_start_max)
    s.ego_v[env] = prm.ego_v0
    s.stop_count[env] = 0
    s.substep[env] = 0
    s.steps[env] = 0
    s.ep_index[env] = episodes
    s.ep_key[env] = key
    s.ep_return[env] = 0.0
    s.alive[env] = True
    s.p[env] = p
    s.v[env] = v0
    s.vdes[env] = vdes
    s.ab[env] = ab
    s.yld[env] = yld
    s.overtaker[env] = overtaker
    s.gen[env] = 0
    s.timer[env] = 0.0
    s.stand[env] = 0
    s.released[env] = False
    draw_pending(s, np.repeat(env, C), np.tile(np.arange(C), n), prm)
