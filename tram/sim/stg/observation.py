"""Observation of the STG intersection: eq. A.5 laid out as tram's "car_set" form.

Flat float32 vector: ego features [p_ego, v_ego, a_ego, delta_ego, a_next_1 .. a_next_6], then
n_obs_cars car slots of [p_ego_cross, p, v, a, delta] (Paper A §3.3, §6.3: xi_1..xi_4 share
ego's part, xi_5 holds the predicted accelerations):
- p_ego: ego's distance to go to the crossing point of the next crossing it has not cleared
  (x^e of A.5), v_ego, a_ego: its speed and last acceleration, delta_ego: the distance of the
  start of the intersection before its crossing point (delta^e);
- a_next_k: a_{t+1}^{e,A}, the acceleration the controller would apply on the next physics
  step under action alpha_k (the controller run one step ahead);
- per car: p_ego_cross, ego's distance to go to that car's crossing point (in the double
  crossing it differs between roads), p, v, a of the car (p^i, v^i, a^i), delta (delta^i).
"observed" (the agent's input): positions divided by sight_range (p_max), speeds by v_max,
accelerations by a_max (§6.3), clipped to [-1, 1]; a car that is not there (absent, or out of
sight) is -1 in every feature. "raw": the same in metres, m/s and m/s^2 (absent cars -1).
"""

from __future__ import annotations

import numpy as np

from tram.control import SlidingModeParams
from tram.sim.layout import ObservationLayout

from .dynamics import predicted_accelerations, visible_cars
from .params import STGParams
from .state import STGState

CAR_FEATURES = ("p_ego_cross", "p", "v", "a", "delta")
ABSENT = -1.0
MODES = ("observed", "raw")


def ego_features(prm: STGParams) -> tuple[str, ...]:
    return ("p_ego", "v_ego", "a_ego", "delta_ego") + tuple(
        f"a_next_{k + 1}" for k in range(prm.n_actions)
    )


def layout(prm: STGParams) -> ObservationLayout:
    ego = ego_features(prm)
    return ObservationLayout(len(ego), prm.n_obs_cars, len(CAR_FEATURES), ego, CAR_FEATURES)


def feature_scales(prm: STGParams) -> tuple[np.ndarray, np.ndarray]:
    """Divisors of the ego (4 + n_actions,) and car (5,) features of the observed form."""
    P, V, A = prm.sight_range, prm.v_max, prm.a_max
    ego = np.array([P, V, A, P] + [A] * prm.n_actions)
    return ego, np.array([P, P, V, A, P])


def next_crossing(ego_p: np.ndarray, prm: STGParams) -> np.ndarray:
    """Ego's distance to go to the crossing point of the first crossing it has not cleared
    (its centre not yet collision_half past it); the last one once all are cleared."""
    if prm.crossings == 1:
        return ego_p
    return np.where(ego_p > -prm.collision_half, ego_p, ego_p + prm.d_cross)


def observe(s: STGState, prm: STGParams, ctl: SlidingModeParams, mode: str = "observed"):
    """(obs (E, dim) float32, visible (E, C), action_mask (E, 2 + C), intention (E, C) int8:
    0 take way, 1 give way, 2 cautious, -1 not there)."""
    E, C = s.p.shape
    F = len(CAR_FEATURES)
    visible = visible_cars(s, prm)
    n_ego = 4 + prm.n_actions
    scaled = mode == "observed"
    P, V, A = prm.sight_range, prm.v_max, prm.a_max

    def put(column, x, scale):  # scaled features: x / scale clipped to [-1, 1]
        column[...] = np.minimum(np.maximum(x / scale, -1.0), 1.0) if scaled else x

    obs = np.empty((E, n_ego + C * F), dtype=np.float32)
    put(obs[:, 0], next_crossing(s.ego_p, prm), P)
    put(obs[:, 1], s.ego_v, V)
    put(obs[:, 2], s.ego_a, A)
    put(obs[:, 3], np.float64(prm.start_distance), P)
    put(obs[:, 4:n_ego], predicted_accelerations(s, visible, prm, ctl), A)
    cars = obs[:, n_ego:].reshape(E, C, F)
    for k, (x, scale) in enumerate(
        (
            (s.ego_p[:, None] + s.lane * prm.d_cross, P),
            (s.p, P),
            (s.v, V),
            (s.a, A),
        )
    ):
        put(cars[:, :, k], x, scale)
    put(cars[:, :, 4], np.float64(prm.start_distance), P)
    cars[~visible] = ABSENT
    action_mask = np.ones((E, prm.n_actions), dtype=bool)
    action_mask[:, 2:] = visible
    intention = np.where(visible, s.intention, -1).astype(np.int8)
    return obs, visible, action_mask, intention
