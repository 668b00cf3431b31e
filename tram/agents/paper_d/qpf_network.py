"""QPF network (Paper D Fig. 3): the Fig. 2 network applied to every particle (depth Z = M),
then the depth-reducing mean of the Q vectors.

`ParticleSetNet` is a `CarSetNet` (same parameters, same state_dict keys) whose forward takes
the flat QPF input of `ParticleLayout`: ego, M x N x F particle cars, M weights. The depth
reduction is the weight-averaged Q, sum_m w_m Q(b_m, .), which is Fig. 3's DepthMean when the
weights are equal (always right after resampling).

The forward is one batched operation over (batch x particles) and runs per particle only
what differs between particles. A gradient step is bound by arithmetic and memory traffic on
(B x M x N) rows, not by per-op overhead (~150 ops, ~1 ms); the earlier forward spent its
time on the ego encoding copied into every particle (a 144- instead of 128-wide joint layer
and its backward), the head per particle, out-of-place relus, and a learner pass over [s; s']
that back-propagated through s' for nothing (bench/bench_qpf.py --profile). Here:

    ego encoder and its share of the first joint layer   once per belief   (.., J)
    car encoder, pooling, car share of the joint layer    (.. x M x N) rows (.., M, J)
    relu, further joint layers, then sum_m w_m h_m        (.., J)
    Q head on the weighted mean                           (.., A)

The head is affine, so sum_m w_m head(h_m) = head(sum_m w_m h_m) + (sum_m w_m - 1) head(0)
exactly; `per_particle_q` is the literal loop over particles the tests and bench compare with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.network import CarSetNet, InputScaler, affine


def _dense_relu(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """relu(x W + b) over the last axis (see `affine`), the relu in place.

    The product is taken on the 2-d (or a group's 3-d) rows and the relu applied to that fresh
    result before any reshape: an in-place op on a view would make autograd copy the whole
    gradient back (CopySlices), and these activations are (.. x M x N) rows.
    """
    lead, d = x.shape[:-1], x.shape[-1]
    if weight.dim() == 2:
        y = torch.addmm(bias, x.reshape(-1, d), weight)
    else:
        y = torch.baddbmm(bias.unsqueeze(1), x.reshape(weight.shape[0], -1, d), weight)
    return torch.relu_(y).view(*lead, -1)


def _input_relu(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """`_dense_relu` for the narrow particle-car input (F = 4 features): the bias as a weight row
    on a column of ones, so the (.. x M x N, H) output is written once by the product (addmm
    first copies the broadcast bias into it: a third of this layer's time)."""
    lead = x.shape[:-1]
    x1 = torch.cat([x, x.new_ones(()).expand(*lead, 1)], -1)
    w1 = torch.cat([weight, bias.unsqueeze(-2)], -2)
    if weight.dim() == 2:
        y = torch.mm(x1.view(-1, x1.shape[-1]), w1)
    else:
        y = torch.bmm(x1.view(weight.shape[0], -1, x1.shape[-1]), w1)
    return torch.relu_(y).view(*lead, -1)


def _joint_relu(h: torch.Tensor, weight: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """relu(h W + shift[.., None, :]) for h (.., M, P), shift (.., J): the shift is added once per
    row of M particles. `torch.matmul` returns a fresh tensor (not a view), so both the add and
    the relu run in place; a group's bmm result is a view, there the add makes a fresh one."""
    if weight.dim() == 2:
        y = torch.matmul(h, weight).add_(shift.unsqueeze(-2))
    else:
        y = torch.bmm(h.reshape(weight.shape[0], -1, h.shape[-1]), weight).view(*h.shape[:-1], -1)
        y = y + shift.unsqueeze(-2)
    return torch.relu_(y)


class ParticleSetNet(CarSetNet):
    """Q(b, .) of a particle set; `n_particles` is the depth Z.

    Works for a single network and for a group with a member axis (`tram.agents.grouped.stack`:
    every parameter lives in a `Dense` layer, inputs (K, .., D)).
    """

    #: the learner runs Q(s', .; theta) apart from the gradient pass (see DQNLearner): here the
    #: step is arithmetic-bound, and a pass over [s; s'] would back-propagate through s' for nothing
    concat_double_forward = False

    def __init__(
        self,
        ego_dim: int,
        car_features: int,
        n_cars: int,
        n_actions: int,
        n_particles: int,
        **kw: Any,
    ):
        super().__init__(ego_dim, car_features, n_cars, n_actions, **kw)
        self.n_particles = int(n_particles)

    @property
    def obs_dim(self) -> int:
        return self.ego_dim + self.n_particles * (self.n_cars * self.car_features + 1)

    def split_particles(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(ego (.., De), cars (.., M, N, F), weights (.., M)) of the flat QPF input."""
        M, N, F_, De = self.n_particles, self.n_cars, self.car_features, self.ego_dim
        cars = obs[..., De : De + M * N * F_].unflatten(-1, (M, N, F_))
        return obs[..., :De], cars, obs[..., De + M * N * F_ :]

    def _mlp(self, mlp, x: torch.Tensor, start: int = 0) -> torch.Tensor:
        for i, layer in enumerate(mlp.layers[start:], start):
            x = (_input_relu if i == 0 and mlp is self.car.body else _dense_relu)(
                x, layer.weight, layer.bias
            )
            if mlp.dropout > 0:
                x = F.dropout(x, mlp.dropout, self.training)
        return x

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        ego, cars, w = self.split_particles(obs)
        present = (cars != self.absent_value).any(-1) if self.empty_cars == "mask" else None
        h_ego = self.ego(ego)  # (.., He): shared by every particle, so computed once
        h_car = self.pool(self._mlp(self.car.body, cars), present)  # (.., M, P)
        # first joint layer on [h_ego, h_car] as relu(h_car W_c + (h_ego W_e + b)): the ego share
        # is added per belief, with no (.., M, He + P) concatenation
        j0, He = self.joint.layers[0], h_ego.shape[-1]
        z_ego = affine(h_ego, j0.weight[..., :He, :], j0.bias)
        z = _joint_relu(h_car, j0.weight[..., He:, :], z_ego)
        if self.joint.dropout > 0:
            z = F.dropout(z, self.joint.dropout, self.training)
        z = self._mlp(self.joint, z, start=1)
        z_mean = (w.unsqueeze(-2) @ z).squeeze(-2)  # sum_m w_m h_m, (.., J): the depth mean
        # the head is affine: head(sum_m w_m h_m) + (sum_m w_m - 1) head(0) = sum_m w_m head(h_m)
        return self.head(z_mean) + (w.sum(-1, keepdim=True) - 1.0) * self.head(
            torch.zeros_like(z_mean)
        )


def per_particle_q(net: ParticleSetNet, obs: torch.Tensor) -> torch.Tensor:
    """sum_m w_m Q(ego, cars_m) with the Fig. 2 network run once per particle (the definition;
    a loop over M, for tests and the bench)."""
    ego, cars, w = net.split_particles(obs)
    q = torch.stack(
        [CarSetNet.forward_split(net, ego, cars[..., m, :, :]) for m in range(net.n_particles)], -2
    )
    return (w.unsqueeze(-1) * q).sum(-2)


def build_particle_network(
    config: DQNConfig,
    ego_dim: int,
    car_features: int,
    n_cars: int,
    n_actions: int,
    n_particles: int,
) -> ParticleSetNet:
    return ParticleSetNet(
        ego_dim,
        car_features,
        n_cars,
        n_actions,
        n_particles,
        ego_hidden=config.ego_hidden,
        car_hidden=config.car_hidden,
        joint_hidden=config.joint_hidden,
        car_reduce=config.car_reduce,
        empty_cars=config.empty_cars,
        dueling=config.dueling,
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
    def from_dict(cls, d: dict[str, Any]) -> ParticleScaler:
        return cls(InputScaler.from_dict(d["inner"]), int(d["n_particles"]))
