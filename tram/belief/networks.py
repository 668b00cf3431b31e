"""QPF network (Paper D Fig. 3): the Fig. 2 network applied to every particle (depth Z = M),
then the depth-reducing mean of the Q vectors.

`ParticleSetNet` is a `CarSetNet` (same parameters, same state_dict keys) whose forward takes
the flat QPF input of `ParticleLayout`: ego, M x N x F particle cars, M weights. The depth
reduction is the weight-averaged Q, sum_m w_m Q(b_m, .), which is Fig. 3's DepthMean when the
weights are equal (always right after resampling).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.network import CarSetNet, InputScaler


class ParticleSetNet(CarSetNet):
    """Q(b, .) of a particle set; `n_particles` is the depth Z."""

    def __init__(self, ego_dim: int, car_features: int, n_cars: int, n_actions: int, n_particles: int, **kw: Any):
        super().__init__(ego_dim, car_features, n_cars, n_actions, **kw)
        self.n_particles = int(n_particles)

    @property
    def obs_dim(self) -> int:
        return self.ego_dim + self.n_particles * (self.n_cars * self.car_features + 1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        M, N, F, De = self.n_particles, self.n_cars, self.car_features, self.ego_dim
        lead = obs.shape[:-1]
        ego = obs[..., :De]
        cars = obs[..., De : De + M * N * F].unflatten(-1, (M, N, F))
        w = obs[..., De + M * N * F :]
        present = (cars != self.absent_value).any(-1) if self.empty_cars == "mask" else None
        h_ego = self.ego(ego).unsqueeze(-2).expand(*lead, M, -1)  # the ego encoding is shared by all particles
        h = torch.cat([h_ego, self.pool(self.car(cars), present)], dim=-1)
        q = self.head(self.joint(h))  # (.., M, A): depth Z = M
        return (w.unsqueeze(-1) * q).sum(-2)


def build_particle_network(config: DQNConfig, ego_dim: int, car_features: int, n_cars: int, n_actions: int,
                           n_particles: int) -> ParticleSetNet:
    return ParticleSetNet(
        ego_dim, car_features, n_cars, n_actions, n_particles,
        ego_hidden=config.ego_hidden, car_hidden=config.car_hidden, joint_hidden=config.joint_hidden,
        car_reduce=config.car_reduce, empty_cars=config.empty_cars, dueling=config.dueling,
        dropout=config.dropout,
    )


@dataclass(frozen=True)
class ParticleScaler:
    """`InputScaler` of one particle's (ego, cars) applied to the flat QPF input; weights unscaled."""

    inner: InputScaler
    n_particles: int

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        De = len(self.inner.ego_scale)
        F = len(self.inner.car_scale)
        N, M = self.inner.n_cars, self.n_particles
        lead = obs.shape[:-1]
        ego = obs[..., :De] / np.asarray(self.inner.ego_scale, np.float32)
        cars = obs[..., De : De + M * N * F].reshape(lead + (M * N, F))
        present = (cars != self.inner.absent_value).any(-1, keepdims=True)
        scale = np.asarray(self.inner.car_scale, np.float32)
        cars = np.where(present, cars / scale, np.float32(self.inner.absent_value))
        w = obs[..., De + M * N * F :]
        return np.concatenate([ego, cars.reshape(lead + (-1,)), w], axis=-1).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "particles", "n_particles": self.n_particles, "inner": self.inner.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ParticleScaler":
        return cls(InputScaler.from_dict(d["inner"]), int(d["n_particles"]))
