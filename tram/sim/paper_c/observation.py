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

from tram.sim.layout import ObservationLayout

from .geometry import goal_position, to_crossing_point, zone_offset
from .params import PaperCParams
from .state import PaperCState

EGO_FEATURES = ("p_goal", "v_ego", "a_ego")
CAR_FEATURES = ("p_ego_start", "p_ego_cross", "p_start", "p_cross", "v", "a")
ABSENT = -1.0
MODES = ("observed", "raw")  # C.7 normalised to [-1, 1] (the agent's input) | in metres, s


def layout(prm: PaperCParams) -> ObservationLayout:
    return ObservationLayout(
        len(EGO_FEATURES), prm.n_obs_cars, len(CAR_FEATURES), EGO_FEATURES, CAR_FEATURES
    )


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


def observe(s: PaperCState, prm: PaperCParams, mode: str = "observed"):
    """Build (obs (E, 3 + 6N) float32, car_mask (E, N), action_mask (E, 2 + N), slot_car (E, N),
    stopping (E, N) int8: 1 stops, 0 drives through, -1 absent). All in slot order."""
    E, C = s.p.shape
    order = slot_cars(s, prm)
    fields = (s.alive, s.lane, s.p, s.v, s.a, s.stop)
    if prm.slot_order != "fixed":
        rows = np.arange(E)[:, None]
        fields = tuple(x[rows, order] for x in fields)
    mask, lane, p_o, v_o, a_o, stop = fields
    p_e = s.ego_p[:, None] + zone_offset(lane, prm)
    ego = np.empty((E, len(EGO_FEATURES)))
    ego[:, 0], ego[:, 1], ego[:, 2] = s.ego_p - goal_position(s.bidir, prm), s.ego_v, s.ego_a
    cars = np.empty((E, C, len(CAR_FEATURES)))
    cars[..., 0], cars[..., 1] = p_e, to_crossing_point(p_e, prm)
    cars[..., 2], cars[..., 3] = p_o, to_crossing_point(p_o, prm)
    cars[..., 4], cars[..., 5] = v_o, a_o
    if mode == "observed":
        ego_scale, car_scale = feature_scales(prm)
        np.clip(np.divide(ego, ego_scale, out=ego), -1.0, 1.0, out=ego)
        np.clip(np.divide(cars, car_scale, out=cars), -1.0, 1.0, out=cars)
    cars[~mask] = ABSENT
    obs = np.empty((E, ego.shape[1] + cars[0].size), dtype=np.float32)
    obs[:, : ego.shape[1]] = ego
    obs[:, ego.shape[1] :] = cars.reshape(E, -1)
    action_mask = np.ones((E, 2 + C), dtype=bool)
    action_mask[:, 2:] = mask
    stopping = np.where(mask, stop, -1).astype(np.int8)
    return obs, mask.copy(), action_mask, np.ascontiguousarray(order), stopping
