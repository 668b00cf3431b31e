"""Scripted baselines on the STG intersection (numpy, batched): what a fixed rule reaches, so
a learner's success rate can be read against it (Paper A gives none; tram's calibration).

Both read the A.5 observation by feature name (tram/sim/stg/observation.py): ego's distance to
go and speed, and per car slot ego's distance to that car's crossing point, the car's distance
to go and speed (positions / sight range, speeds / v_max; -1 where no car is).
Actions: 0 = keep set speed (A.1), 1 = stop in front of the intersection.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tram.sim.layout import ObservationLayout, split_observation

KEEP_SPEED, STOP = 0, 1


class KeepSpeed:
    """Always alpha_1: drive on at the set speed, whatever crosses."""

    name = "keep_speed"
    observation = "observed"

    def __init__(self, layout: ObservationLayout) -> None:
        self.layout = layout

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Stateless."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return np.full(np.asarray(obs).shape[0], KEEP_SPEED, dtype=np.int64)


class TimeGap(KeepSpeed):
    """Keep the set speed unless a car's constant-speed arrival at its crossing point falls
    within `margin` seconds of ego's at the same point; then stop in front of it.

    Distances and speeds are unscaled with `sight_range` and `v_max` (the env's defaults); a
    crossing point already passed (distance < 0) by ego or the car is no conflict.
    """

    name = "time_gap"

    def __init__(
        self,
        layout: ObservationLayout,
        margin: float = 2.0,
        sight_range: float = 100.0,
        v_max: float = 30.0,
    ) -> None:
        super().__init__(layout)
        self.margin, self.sight, self.v_max = float(margin), float(sight_range), float(v_max)
        names = layout.car_names
        self._ego_cross, self._p, self._v = (
            names.index(n) for n in ("p_ego_cross", "p", "v")
        )  # fmt: skip
        self._v_ego = layout.ego_names.index("v_ego")

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        ego, cars = split_observation(np.asarray(obs, dtype=np.float64), self.layout)
        present = ~np.all(cars == -1.0, axis=-1)
        v_ego = np.maximum(ego[:, self._v_ego] * self.v_max, 0.5)[:, None]
        d_ego = cars[..., self._ego_cross] * self.sight
        d_car = cars[..., self._p] * self.sight
        v_car = np.maximum(cars[..., self._v] * self.v_max, 0.5)
        conflict = (
            present
            & (d_ego > 0)
            & (d_car > -3.0)  # a car inside the crossing still blocks it
            & (np.abs(d_car / v_car - d_ego / v_ego) < self.margin)
        )
        return np.where(conflict.any(axis=1), STOP, KEEP_SPEED).astype(np.int64)
