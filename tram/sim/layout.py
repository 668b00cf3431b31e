"""Where each feature lives in a flat car-set observation: ego features, then N car slots of F
features each (every simulator's observation has this shape; Paper C's layout of eq. C.7 is
built in tram/sim/paper_c/observation.py, Paper D's in tram/sim/paper_d/observation.py)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ObservationLayout:
    """Where each feature lives in the flat observation vector."""

    ego_dim: int
    n_cars: int
    car_features: int
    ego_names: tuple[str, ...]
    car_names: tuple[str, ...]

    @property
    def dim(self) -> int:
        return self.ego_dim + self.n_cars * self.car_features

    @property
    def feature_names(self) -> tuple[str, ...]:
        cars = tuple(f"car{n}_{f}" for n in range(self.n_cars) for f in self.car_names)
        return self.ego_names + cars

    def index(self, name: str) -> int:
        return self.feature_names.index(name)


def split_observation(obs: np.ndarray, layout: ObservationLayout):
    """(E, dim) -> ego (E, ego_dim), cars (E, n_cars, car_features) (views, no copy)."""
    obs = np.asarray(obs)
    ego = obs[..., : layout.ego_dim]
    cars = obs[..., layout.ego_dim :].reshape(obs.shape[:-1] + (layout.n_cars, layout.car_features))
    return ego, cars
