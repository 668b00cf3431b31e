"""The common network of Paper D, Fig. 2, as composable blocks.

    ego features  (.., ego_dim)  -> EgoEncoder (FC, ReLU)            -> (.., H_ego)
    car features  (.., N, F)     -> SharedCarEncoder (Conv1d k=1)    -> (.., N, H_car)
                                 -> CarPool (flatten = CONCAT | max | mean)
    concat -> joint FC layers (ReLU) -> QHead (plain or dueling)     -> (.., n_actions)

A flat observation (an env kind whose `observation_form` is "flat": a plain vector, no car
slots) goes through `FlatNet` instead: the same network without its car branch, fully connected
layers (`ego_hidden`, then `joint_hidden`) and the Q head.

Every block works on arbitrary leading axes, so the same network evaluates a batch (B, ...),
a batch of particle sets (B, Z, ...) for QPF / QMDP (followed by `DepthMean`, the depth-reducing
layer of Fig. 3), or an ensemble member of Paper C. The per-car encoder applies one set of weights
to every car slot (Papers A-C: "shared weights"; Paper C: a 1-D convolution with kernel and stride
equal to the per-car feature count); it is written as an affine layer over the last axis, which is the
same operation as `Conv1d(kernel_size=1)` over the car axis and is faster on CPU.

Input scaling to about [-1, 1] (Papers B, C) is done once per observation by `InputScaler`
(tram/sim/scaling.py, numpy, outside the network; re-exported here), so replayed mini-batches
are not rescaled at every gradient step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from tram.agents.dqn.config import DQNConfig
from tram.sim.scaling import InputScaler as InputScaler  # re-exported: agents import it from here


def affine(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """x W + b over the last axis of x.

    A single layer has weight (in, out), bias (out,) and x (.., in). A group of K layers (one
    per member, see `tram.agents.grouped`) has weight (K, in, out), bias (K, out) and x
    (K, .., in): member k's rows meet only member k's weights, in one batched matmul.
    """
    lead = x.shape[:-1]
    if weight.dim() == 2:
        return torch.addmm(bias, x.reshape(-1, x.shape[-1]), weight).view(*lead, -1)
    x = x.reshape(weight.shape[0], -1, x.shape[-1])
    return torch.baddbmm(bias.unsqueeze(1), x, weight).view(*lead, -1)


class Dense(nn.Module):
    """Affine layer y = x W + b over the last axis, any leading axes (see `affine`).

    Same maths and initialisation as `nn.Linear`; the weight is stored (in, out) so that the
    weight gradient is the fast `x^T g` product on CPU (4x faster for the narrow car input).
    `tram.agents.grouped.stack` turns K of them into one layer with a leading member axis.
    """

    def __init__(self, in_dim: int, out_dim: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)
        self.weight = nn.Parameter(torch.empty(in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return affine(x, self.weight, self.bias)


def members_of(network: nn.Module) -> int | None:
    """K for a network whose `Dense` layers carry a leading member axis, None for a single one."""
    for m in network.modules():
        if isinstance(m, Dense):
            return int(m.weight.shape[0]) if m.weight.dim() == 3 else None
    return None


class MLP(nn.Module):
    """Dense + ReLU (+ dropout) layers; written as one loop to keep per-call overhead low."""

    def __init__(self, in_dim: int, widths: Sequence[int], dropout: float = 0.0):
        super().__init__()
        self.layers = nn.ModuleList()
        for w in widths:
            self.layers.append(Dense(in_dim, w))
            in_dim = w
        self.out_dim = in_dim
        self.dropout = float(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = torch.relu(affine(x, layer.weight, layer.bias))
            if self.dropout > 0:
                x = F.dropout(x, self.dropout, self.training)
        return x


class EgoEncoder(nn.Module):
    """Fully connected layers on the ego features, (.., ego_dim) -> (.., out_dim)."""

    def __init__(self, ego_dim: int, hidden: Sequence[int] = (16,), dropout: float = 0.0):
        super().__init__()
        self.body = MLP(ego_dim, hidden, dropout)
        self.out_dim = self.body.out_dim

    def forward(self, ego: torch.Tensor) -> torch.Tensor:
        return self.body(ego)


class SharedCarEncoder(nn.Module):
    """The same layers applied to every car slot, (.., N, F) -> (.., N, out_dim).

    Equivalent to a stack of Conv1d(kernel_size=1) over the car axis; permutation-equivariant
    over car slots by construction.
    """

    def __init__(self, car_features: int, hidden: Sequence[int] = (32,), dropout: float = 0.0):
        super().__init__()
        self.body = MLP(car_features, hidden, dropout)
        self.out_dim = self.body.out_dim

    def forward(self, cars: torch.Tensor) -> torch.Tensor:
        return self.body(cars)


class CarPool(nn.Module):
    """Join per-car encodings (.., N, H) into one vector.

    "flatten": concatenate the slots in order (Fig. 2 CONCAT; slots are sorted nearest first, so
    each slot keeps its own downstream weights as W_3i in eqs. A.12/B.12) -> (.., N*H).
    "max" / "mean": symmetric pooling over slots (permutation-invariant) -> (.., H).
    `present` (.., N) bool, when given, removes absent slots: zeros for flatten, ignored by mean,
    -inf for max (an all-absent set pools to 0).
    """

    def __init__(self, mode: str, n_cars: int, width: int):
        super().__init__()
        if mode not in ("flatten", "max", "mean"):
            raise ValueError(f"unknown car pooling {mode!r}")
        self.mode = mode
        self.out_dim = n_cars * width if mode == "flatten" else width

    def forward(self, h: torch.Tensor, present: torch.Tensor | None = None) -> torch.Tensor:
        if self.mode == "flatten":
            if present is not None:
                h = h * present.unsqueeze(-1).to(h.dtype)
            return h.flatten(-2)
        if self.mode == "mean":
            if present is None:
                return h.mean(-2)
            w = present.unsqueeze(-1).to(h.dtype)
            return (h * w).sum(-2) / w.sum(-2).clamp_min(1.0)
        if present is None:
            return h.amax(-2)
        pooled = h.masked_fill(~present.unsqueeze(-1), float("-inf")).amax(-2)
        return torch.where(torch.isfinite(pooled), pooled, torch.zeros_like(pooled))


class QHead(nn.Module):
    """One Q-value per action: linear, or dueling V(s) + A(s,a) - mean_a A(s,a) (Wang 2016)."""

    def __init__(self, in_dim: int, n_actions: int, dueling: bool = False):
        super().__init__()
        self.dueling = dueling
        self.advantage = Dense(in_dim, n_actions)
        self.value = Dense(in_dim, 1) if dueling else None

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        a = self.advantage(h)
        if self.value is None:
            return a
        return self.value(h) + a - a.mean(-1, keepdim=True)


class DepthMean(nn.Module):
    """Depth-reducing layer of QPF (Fig. 3): mean of Q over the depth (particle) axis, (B, Z, A) -> (B, A)."""

    def __init__(self, dim: int = -2):
        super().__init__()
        self.dim = dim

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return q.mean(self.dim)


class CarSetNet(nn.Module):
    """The Fig. 2 network: Q(ego, cars) for any leading axes.

    `forward(obs)` takes the flat, already scaled (see `InputScaler`) observation
    (.., ego_dim + n_cars * car_features); `forward_split(ego, cars)` takes (.., ego_dim) and
    (.., N, F). Absent car slots (all features equal to `absent_value`) go through the shared
    encoder as they are ("fill", the papers' -1) or are removed in the pooling ("mask").
    """

    def __init__(
        self,
        ego_dim: int,
        car_features: int,
        n_cars: int,
        n_actions: int = 2,
        *,
        ego_hidden: Sequence[int] = (16,),
        car_hidden: Sequence[int] = (32,),
        joint_hidden: Sequence[int] = (64,),
        car_reduce: str = "flatten",
        empty_cars: str = "fill",
        dueling: bool = False,
        dropout: float = 0.0,
        absent_value: float = -1.0,
    ):
        super().__init__()
        self.ego_dim, self.car_features, self.n_cars, self.n_actions = (
            ego_dim,
            car_features,
            n_cars,
            n_actions,
        )
        self.empty_cars = empty_cars
        self.absent_value = float(absent_value)
        self.ego = EgoEncoder(ego_dim, ego_hidden, dropout)
        self.car = SharedCarEncoder(car_features, car_hidden, dropout)
        self.pool = CarPool(car_reduce, n_cars, self.car.out_dim)
        self.joint = MLP(self.ego.out_dim + self.pool.out_dim, joint_hidden, dropout)
        self.head = QHead(self.joint.out_dim, n_actions, dueling)

    @property
    def obs_dim(self) -> int:
        return self.ego_dim + self.n_cars * self.car_features

    def split(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ego = obs[..., : self.ego_dim]
        cars = obs[..., self.ego_dim : self.obs_dim].unflatten(-1, (self.n_cars, self.car_features))
        return ego, cars

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.forward_split(*self.split(obs))

    def forward_split(self, ego: torch.Tensor, cars: torch.Tensor) -> torch.Tensor:
        present = (cars != self.absent_value).any(-1) if self.empty_cars == "mask" else None
        h = torch.cat([self.ego(ego), self.pool(self.car(cars), present)], dim=-1)
        return self.head(self.joint(h))

    # --- the gradient by hand (DQNLearner's fast path; the same numbers as autograd's) -----------
    # A Paper D update at batch 128 is bound by per-op overhead: autograd's graph of ~25 nodes
    # and the module calls cost ~0.4 ms of a ~1 ms step. `forward_cached` keeps each layer's
    # input and relu output as row matrices and `backward_cached` runs the chain rule on them
    # with the kernels autograd would call (mm, sum, threshold_backward), ~20 ops in all.

    @property
    def manual_backward(self) -> bool:
        """True when `forward_cached` / `backward_cached` give this network's gradient: the Fig. 2
        network itself (not a subclass with its own forward), flatten pooling of filled slots, no
        dropout, a plain Q head."""
        return (
            type(self).forward is CarSetNet.forward
            and type(self).forward_split is CarSetNet.forward_split
            and self.pool.mode == "flatten"
            and self.empty_cars == "fill"
            and self.head.value is None
            and all(m.dropout == 0 for m in (self.ego.body, self.car.body, self.joint))
        )

    def _layer_params(self) -> tuple[list, list, list, tuple]:
        """(weight, bias) of the ego, car and joint layers and the head, read without module
        attribute lookups (they cost as much as the small kernels). The Dense modules are
        listed once: they are never replaced (stack / member replace their parameters)."""
        order = self.__dict__.get("_dense_order")
        if order is None:
            ne, nc = len(self.ego.body.layers), len(self.car.body.layers)
            dense = [*self.ego.body.layers, *self.car.body.layers, *self.joint.layers]
            order = self.__dict__["_dense_order"] = (dense + [self.head.advantage], ne, nc)
        dense, ne, nc = order
        wb = [(m._parameters["weight"], m._parameters["bias"]) for m in dense]
        return wb[:ne], wb[ne : ne + nc], wb[ne + nc : -1], wb[-1]

    def forward_cached(self, obs: torch.Tensor) -> tuple[torch.Tensor, list]:
        """Q(obs) as `forward` for obs (R, D), or (K, R, D) for a group, and the row matrices
        `backward_cached` needs: [(input, relu output) per hidden layer], head input. No grad."""
        ego_l, car_l, joint_l, (wq, bq) = self._layer_params()
        group = wq.dim() == 3
        De, F_ = self.ego_dim, self.car_features
        lead = (wq.shape[0], -1) if group else (-1,)
        e = obs[..., :De]
        c = obs[..., De : self.obs_dim].reshape(*lead, F_)  # (R N, F): one row per car slot
        cache = []
        for layers, x in ((ego_l, e), (car_l, c)):
            for w, b in layers:
                y = (torch.baddbmm(b.unsqueeze(1), x, w) if group else torch.addmm(b, x, w)).relu_()
                cache.append((x, y))
                x = y
            if layers is ego_l:
                e = x
            else:
                c = x
        x = torch.cat([e, c.reshape(*lead, self.n_cars * c.shape[-1])], -1)  # flatten pooling
        for w, b in joint_l:
            y = (torch.baddbmm(b.unsqueeze(1), x, w) if group else torch.addmm(b, x, w)).relu_()
            cache.append((x, y))
            x = y
        cache.append(x)
        q = torch.baddbmm(bq.unsqueeze(1), x, wq) if group else torch.addmm(bq, x, wq)
        return q, cache

    def backward_cached(self, cache: list, dq: torch.Tensor) -> None:
        """Write dL/dtheta into each parameter's .grad, given dL/dQ (n, A), or (K, n, A), for the
        first n rows of the `forward_cached` pass (the others, e.g. s' of [s; s'], get none)."""
        ego_l, car_l, joint_l, head = self._layer_params()
        group = head[0].dim() == 3
        n = dq.shape[-2]

        def rows(x: torch.Tensor, k: int) -> torch.Tensor:
            return x[:, :k] if group else x[:k]

        def layer(w: torch.Tensor, b: torch.Tensor, x: torch.Tensor, g: torch.Tensor, inp: bool):
            if group:
                _write_grad(w, torch.bmm, x.transpose(1, 2), g)
                _write_grad(b, torch.sum, g, 1)
                return torch.bmm(g, w.transpose(1, 2)) if inp else None
            _write_grad(w, torch.mm, x.t(), g)
            _write_grad(b, torch.sum, g, 0)
            return torch.mm(g, w.t()) if inp else None

        ne, nc = len(ego_l), len(car_l)
        g = layer(*head, rows(cache[-1], n), dq, True)
        for (w, b), (x, y) in zip(reversed(joint_l), reversed(cache[ne + nc : -1]), strict=True):
            g = layer(w, b, rows(x, n), _relu_grad(g, rows(y, n), 0), True)
        He = ego_l[-1][0].shape[-1] if ego_l else self.ego_dim
        lead = (g.shape[0], -1) if group else (-1,)
        for layers, acts, gi, k in (
            (ego_l, cache[:ne], g[..., :He], n),
            (car_l, cache[ne : ne + nc], g[..., He:], n * self.n_cars),
        ):
            if layers:
                gi = gi.reshape(*lead, layers[-1][0].shape[-1])
            for i in range(len(layers) - 1, -1, -1):
                x, y = acts[i]
                gi = _relu_grad(gi, rows(y, k), 0)
                gi = layer(*layers[i], rows(x, k), gi, i > 0)


_relu_grad = torch.ops.aten.threshold_backward  # (g, relu output, 0): autograd's ReluBackward


def _write_grad(p: torch.Tensor, op, *args) -> None:
    """p.grad = op(*args) (an mm or sum), written into an existing .grad in place."""
    if p.grad is None:
        p.grad = op(*args)
    else:
        op(*args, out=p.grad)


class FlatNet(nn.Module):
    """Q(obs) of a flat observation (.., obs_dim) for any leading axes: fully connected ReLU
    layers and a plain or dueling Q head (a CarSetNet with no car branch). All its parameters
    live in `Dense` layers, so seed groups stack it like the car-set network."""

    def __init__(
        self,
        obs_dim: int,
        n_actions: int = 2,
        *,
        hidden: Sequence[int] = (16, 64),
        dueling: bool = False,
        dropout: float = 0.0,
    ):
        super().__init__()
        if obs_dim < 1:
            raise ValueError(f"a flat observation needs at least one feature, got {obs_dim}")
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        self.body = MLP(self.obs_dim, hidden, dropout)
        self.head = QHead(self.body.out_dim, self.n_actions, dueling)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(obs))


def build_flat_network(config: DQNConfig, obs_dim: int, n_actions: int = 2) -> FlatNet:
    """The FlatNet that `config` describes: its ego widths then its joint widths (the pooling
    and empty-car options have nothing to act on)."""
    return FlatNet(
        obs_dim,
        n_actions,
        hidden=(*config.ego_hidden, *config.joint_hidden),
        dueling=config.dueling,
        dropout=config.dropout,
    )


def build_network(
    config: DQNConfig, ego_dim: int, car_features: int, n_cars: int, n_actions: int = 2
) -> CarSetNet:
    """The CarSetNet that `config` describes."""
    return CarSetNet(
        ego_dim,
        car_features,
        n_cars,
        n_actions,
        ego_hidden=config.ego_hidden,
        car_hidden=config.car_hidden,
        joint_hidden=config.joint_hidden,
        car_reduce=config.car_reduce,
        empty_cars=config.empty_cars,
        dueling=config.dueling,
        dropout=config.dropout,
    )
