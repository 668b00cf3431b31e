"""Observation of the Paper C intersection: the state of eq. C.7, normalised to [-1, 1].

Flat float32 vector: ego [p_e^g, v_e, a_e], then N = n_obs_cars car slots of
[p_e^{s,j}, p_e^{c,j}, p_o^{s,j}, p_o^{c,j}, v_o^j, a_o^j] (Sect. 3.2). Positions are divided by
pos_scale, speeds by v_scale, accelerations by a_scale, then clipped to [-1, 1]; empty slots are
-1 in every feature (Sect. 3.4). Slot order ("slot_order"): "fixed" keeps each car in its slot
for the whole episode (slots were ordered nearest crossing point first at reset), so "follow
car j" means the same car at every decision; "distance" sorts by p_o^c at every decision.
"""

from __future__ import annotations

import numpy as np

from tram.sim.observation import ObservationLayout

from .geometry import goal_position, to_crossing_point, zone_offset
from .params import PaperCParams
from .state import PaperCState

EGO_FEATURES = ("p_goal", "v_ego", "a_ego")
CAR_FEATURES = ("p_ego_start", "p_ego_cross", "p_start", "p_cross", "v", "a")
ABSENT = -1.0
MODES = ("normalized", "raw")


def layout(prm: PaperCParams) -> ObservationLayout:
    return ObservationLayout(len(EGO_FEATURES), prm.n_obs_cars, len(CAR_FEATURES), EGO_FEATURES,
                             CAR_FEATURES)


def feature_scales(prm: PaperCParams) -> tuple[np.ndarray, np.ndarray]:
    """Divisors of the ego (3,) and car (6,) features of the normalised observation."""
    P, V, A = prm.pos_scale, prm.v_scale, prm.a_scale
    return np.array([P, V, A]), np.array([P, P, P, P, V, A])


def slot_cars(s: PaperCState, prm: PaperCParams) -> np.ndarray:
    """Car index shown in each observation slot, (E, C); absent cars last."""
    E, C = s.p.shape
    if prm.slot_order == "fixed":
        return np.broadcast_to(np.arange(C), (E, C))
    return np.argsort(np.where(s.alive, s.p, np.inf), axis=1, kind="stable")


def observe(s: PaperCState, prm: PaperCParams, mode: str = "normalized"):
    """Build (obs (E, 3 + 6N) float32, car_mask (E, N), action_mask (E, 2 + N), slot_car (E, N),
    stopping (E, N) int8: 1 stops, 0 drives through, -1 absent). All in slot order."""
    E, C = s.p.shape
    order = slot_cars(s, prm)
    take = lambda a: np.take_along_axis(a, order, axis=1)
    mask = take(s.alive)
    p_o = take(s.p)
    p_e = s.ego_p[:, None] + zone_offset(take(s.lane), prm)
    ego = np.stack([s.ego_p - goal_position(s.bidir, prm), s.ego_v, s.ego_a], axis=1)
    cars = np.stack([p_e, to_crossing_point(p_e, prm), p_o, to_crossing_point(p_o, prm),
                     take(s.v), take(s.a)], axis=2)
    if mode == "normalized":
        ego_scale, car_scale = feature_scales(prm)
        ego = np.clip(ego / ego_scale, -1.0, 1.0)
        cars = np.clip(cars / car_scale, -1.0, 1.0)
    cars = np.where(mask[:, :, None], cars, ABSENT)
    obs = np.concatenate([ego, cars.reshape(E, C * len(CAR_FEATURES))], axis=1).astype(np.float32)
    action_mask = np.concatenate([np.ones((E, 2), dtype=bool), mask], axis=1)
    stopping = np.where(mask, take(s.stop), -1).astype(np.int8)
    return obs, mask, action_mask, np.ascontiguousarray(order), stopping
