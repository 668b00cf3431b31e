"""Observations of the Paper D intersection: noisy D.12-D.14, the oracle state D.11, and the
true state without intentions ("true": D.11 less zeta, the fully observable MDP without
intention of ch. 4.2).

Flat float32 vector: ego features then N car slots of F features each. Car slots are sorted by
(observed) distance to the intersection, nearest first; absent slots hold -1 (as in the
papers) and are reported in a mask.
"""

from __future__ import annotations

import numpy as np

from tram.sim import rng
from tram.sim.layout import ObservationLayout

from . import streams
from .params import IntersectionParams
from .state import SimState

EGO_FEATURES = ("p_goal", "p_int", "v_ego", "t_stop")
OBSERVED_CAR_FEATURES = ("p_hat", "v_hat")
ORACLE_CAR_FEATURES = ("p", "v", "zeta_tw", "zeta_yd")
TRUE_CAR_FEATURES = ("p", "v")
ABSENT = -1.0
MODES = ("observed", "oracle", "true")
_CAR_FEATURES = {
    "observed": OBSERVED_CAR_FEATURES,
    "oracle": ORACLE_CAR_FEATURES,
    "true": TRUE_CAR_FEATURES,
}


def layout_for_mode(mode: str, n_cars: int = 4) -> ObservationLayout:
    """Paper D's layout of observation `mode` ("observed", "oracle", "true") with n_cars slots."""
    if mode not in MODES:
        raise ValueError(f"observation must be one of {MODES}, got {mode!r}")
    names = _CAR_FEATURES[mode]
    return ObservationLayout(len(EGO_FEATURES), n_cars, len(names), EGO_FEATURES, names)


def ego_features(s: SimState, prm: IntersectionParams) -> np.ndarray:
    """Exact ego part (E, 4) of D.11/D.12: [p_goal, p_int, v_ego, t_stop]."""
    p_goal = s.ego_p + (prm.lane_width + prm.goal_distance)
    return np.stack([p_goal, s.ego_p, s.ego_v, s.stop_count * prm.dt_physics], axis=1)


def noisy_cars(s: SimState, prm: IntersectionParams):
    """Eqs. D.13-D.14: p_hat = p + eps_p, v_hat = v + eps_v, keyed by (decision step, slot)."""
    C = s.p.shape[1]
    j = np.arange(C)[None, :]
    t = s.steps[:, None]
    key = s.ep_key[:, None]
    zp, zv = rng.normal_pair(key, streams.T_NOISE, t, j)
    return s.p + prm.sigma_p * zp, s.v + prm.sigma_v * zv


def observe(s: SimState, prm: IntersectionParams, mode: str):
    """Build (obs, oracle_obs, car_mask, car_id, intention), all with the same slot order.

    Slots are sorted by the distance the agent sees: observed (noisy) for mode "observed",
    true for "oracle" and "true". car_id = episode << 20 | slot << 16 | generation; intention
    is the one that drives the car now: 0 = take way (a released yielder included, see
    dynamics.released_update), 1 = yield, -1 = absent.
    """
    E, C = s.p.shape
    N = prm.n_obs_cars
    ego = ego_features(s, prm)
    if mode == "observed":
        p_hat, v_hat = noisy_cars(s, prm)
        sort_key = np.where(s.alive, p_hat, np.inf)
    else:
        sort_key = np.where(s.alive, s.p, np.inf)
    order = np.argsort(sort_key, axis=1, kind="stable")
    take = lambda a: np.take_along_axis(a, order, axis=1)  # noqa: E731
    mask = take(s.alive)
    yld = take(s.yld & ~s.released)
    cars_true = np.stack(
        [take(s.p), take(s.v), (~yld).astype(np.float64), yld.astype(np.float64)], axis=2
    )
    oracle = np.full((E, N, 4), ABSENT)
    oracle[:, :C] = np.where(mask[:, :, None], cars_true, ABSENT)
    car_mask = np.zeros((E, N), dtype=bool)
    car_mask[:, :C] = mask
    ids = (s.ep_index[:, None] << 20) | (np.arange(C)[None, :] << 16) | s.gen
    car_id = np.full((E, N), -1, dtype=np.int64)
    car_id[:, :C] = np.where(mask, take(ids), -1)
    intention = np.full((E, N), -1, dtype=np.int8)
    intention[:, :C] = np.where(mask, yld, -1)
    oracle_obs = np.concatenate([ego, oracle.reshape(E, N * 4)], axis=1).astype(np.float32)
    if mode == "observed":
        cars = np.full((E, N, 2), ABSENT)
        cars[:, :C] = np.where(
            mask[:, :, None], np.stack([take(p_hat), take(v_hat)], axis=2), ABSENT
        )
        obs = np.concatenate([ego, cars.reshape(E, N * 2)], axis=1).astype(np.float32)
    elif mode == "true":
        cars = np.full((E, N, 2), ABSENT)
        cars[:, :C] = np.where(mask[:, :, None], cars_true[:, :, :2], ABSENT)
        obs = np.concatenate([ego, cars.reshape(E, N * 2)], axis=1).astype(np.float32)
    else:
        obs = oracle_obs
    return obs, oracle_obs, car_mask, car_id, intention
