"""Input scaling of flat car-set observations to about [-1, 1] (Papers B, C), numpy only.

Each env kind's `scaler` builds one from its scenario's ranges; the agents apply it once per
observation, outside their networks (tram.agents.dqn.network re-exports it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class InputScaler:
    """Divide ego features and present-car features by fixed scales; absent slots stay -1.

    Papers B, C: "the input vector is normalized to the range [-1, 1]" and empty slots are -1.
    """

    ego_scale: tuple[float, ...]
    car_scale: tuple[float, ...]
    n_cars: int
    absent_value: float = -1.0

    @classmethod
    def identity(cls, ego_dim: int, car_features: int, n_cars: int) -> InputScaler:
        return cls((1.0,) * ego_dim, (1.0,) * car_features, n_cars)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        ego_dim, F_ = len(self.ego_scale), len(self.car_scale)
        ego = obs[..., :ego_dim] / np.asarray(self.ego_scale, np.float32)
        cars = obs[..., ego_dim:].reshape(obs.shape[:-1] + (self.n_cars, F_))
        present = (cars != self.absent_value).any(-1, keepdims=True)
        cars = np.where(
            present, cars / np.asarray(self.car_scale, np.float32), np.float32(self.absent_value)
        )
        return np.concatenate([ego, cars.reshape(obs.shape[:-1] + (-1,))], axis=-1).astype(
            np.float32
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "ego_scale": list(self.ego_scale),
            "car_scale": list(self.car_scale),
            "n_cars": self.n_cars,
            "absent_value": self.absent_value,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> InputScaler:
        return cls(
            tuple(float(x) for x in d["ego_scale"]),
            tuple(float(x) for x in d["car_scale"]),
            int(d["n_cars"]),
            float(d.get("absent_value", -1.0)),
        )
