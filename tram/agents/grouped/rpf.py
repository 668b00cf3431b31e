"""Ensemble RPF (Paper C, §2.2, eqs. C.4-C.5, Algorithm 2): K Q-networks with randomized prior
functions, trained on a bootstrapped replay, as one network with a member axis.

    Q_k(s, a) = f(s, a; theta_k) + beta * p(s, a; theta_hat_k)                       (C.4)
    L(theta_k) = E_{M_k} [(r + gamma Q_k^-(s', argmax_a' Q_k(s', a')) - Q_k(s, a))^2]  (C.5, double)

f is the trainable group, p a fixed group of the same architecture (its randomly initialised
weights never change: no gradient, not in the optimiser), and Q_k^- = f(.; theta_k^-) + beta p.
The K members are one module trained by `DQNLearner` in one backward pass with one Adam; their
mini-batches come from `BootstrapReplay` (member k samples only the experiences it admitted).
Acting (Algorithm 2 lines 7-9): each episode draws one member nu ~ U{1..K} and follows it greedily.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.members import build_group
from tram.agents.dqn.network import build_network
from tram.validation import check_field_types


@dataclass(frozen=True)
class RPFConfig:
    """The parameters Algorithm 2 adds to DQN (Paper C Table 2)."""

    members: int = 10  # number of ensemble members K
    prior_scale: float = 1.0  # prior scale factor beta
    p_add: float = 0.5  # probability that a new experience joins a member's replay m_k

    def __post_init__(self) -> None:
        check_field_types(self, exact_ints=True)  # `members = "ten"` in a train table
        # K >= 1 members; beta >= 0 (0: no prior, plain bootstrapped DQN ensemble; a negative
        # beta is the same prior mirrored, never what Table 2 means); p_add a probability that
        # a member admits an experience, 0 excluded (a member would never learn)
        if self.members < 1:
            raise ValueError(f"members must be >= 1, got {self.members} (e.g. members = 10)")
        if not 0.0 <= self.prior_scale < math.inf:
            raise ValueError(
                f"prior_scale must be a finite number >= 0, got {self.prior_scale!r} "
                "(e.g. prior_scale = 1.0, its default)"
            )
        if not 0.0 < self.p_add <= 1.0:
            raise ValueError(f"p_add must be in (0, 1], got {self.p_add} (e.g. p_add = 0.5)")


def paper_c_config(**overrides) -> DQNConfig:
    """DQNConfig with Paper C's Table 2 training values and §3.4 network.

    Network: per-car convolutions of 32 (size and stride = the car's features) and 16 (size 1)
    filters are the shared per-car encoder (32, 16); ego FC 16; joint FC 64; dueling head.
    Training: double DQN with the Huber loss (delta 10), Adam lr 5e-4, gamma 0.99, batch 32,
    replay 500,000, target copy every 20,000 steps, learning from step 50,000.
    """
    base = DQNConfig(
        batch_size=32,
        learning_rate=5e-4,
        gamma=0.99,
        replay_size=500_000,
        target_update=20_000,
        double=True,
        huber=True,
        huber_delta=10.0,
        learning_starts=50_000,
        eps_start=1.0,
        eps_end=0.05,
        eps_decay_steps=1_000_000,
        ego_hidden=(16,),
        car_hidden=(32, 16),
        joint_hidden=(64,),
        car_reduce="flatten",
        dueling=True,
    )
    return replace(base, **overrides)


def member_seeds(seed: int, members: int, stream: int) -> list[int]:
    """Torch seeds of the K members of run `seed`: stream 0 = trainable nets, 1 = priors."""
    state = np.random.SeedSequence([int(seed), int(stream)]).generate_state(members)
    return [int(s) for s in state]


class RandomizedPrior(nn.Module):
    """Q = f + beta * p over a member axis (eq. C.4); p is fixed and kept in eval mode."""

    def __init__(self, trainable: nn.Module, prior: nn.Module, beta: float):
        super().__init__()
        self.trainable = trainable
        self.prior = prior
        self.beta = float(beta)
        for p in self.prior.parameters():
            p.requires_grad_(False)
        self.prior.eval()

    def train(self, mode: bool = True) -> RandomizedPrior:
        super().train(mode)
        self.prior.eval()  # the prior is a fixed function: never dropout noise
        return self

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            p = self.prior(obs)
        return self.trainable(obs) + self.beta * p

    # the observation layout of the member networks (what DQNAgent and checkpoints read)
    @property
    def ego_dim(self) -> int:
        return self.trainable.ego_dim

    @property
    def car_features(self) -> int:
        return self.trainable.car_features

    @property
    def n_cars(self) -> int:
        return self.trainable.n_cars

    @property
    def n_actions(self) -> int:
        return self.trainable.n_actions


def build_ensemble(
    config: DQNConfig,
    rpf: RPFConfig,
    seed: int,
    ego_dim: int,
    car_features: int,
    n_cars: int,
    n_actions: int = 2,
    make: Callable[[], nn.Module] | None = None,
) -> RandomizedPrior:
    """The K-member ensemble of run `seed`: trainable and prior groups, each member its own seed."""
    make = make or (lambda: build_network(config, ego_dim, car_features, n_cars, n_actions))
    trainable = build_group(make, member_seeds(seed, rpf.members, 0))
    prior = build_group(make, member_seeds(seed, rpf.members, 1))
    return RandomizedPrior(trainable, prior, rpf.prior_scale)


def ensemble_q(network: nn.Module, obs: torch.Tensor, members: int) -> torch.Tensor:
    """Every member's Q on the same observations: (E, D) -> (K, E, A)."""
    return network(obs.unsqueeze(0).expand(members, *obs.shape))


def draw_acting_members(
    rng: np.random.Generator, members: int, nu: np.ndarray | None, new_episode: np.ndarray
) -> np.ndarray:
    """nu ~ U{0..K-1} for every environment that starts an episode (Algorithm 2 line 7)."""
    new_episode = np.asarray(new_episode, bool)
    fresh = rng.integers(0, members, size=new_episode.shape)
    return fresh if nu is None else np.where(new_episode, fresh, nu)


def thompson_actions(
    q: np.ndarray, nu: np.ndarray, action_mask: np.ndarray | None = None
) -> np.ndarray:
    """argmax_a Q_nu(s, a) per environment (Algorithm 2 line 9); q is (K, E, A)."""
    q_nu = q[nu, np.arange(q.shape[1])]
    if action_mask is not None:
        q_nu = np.where(action_mask, q_nu, -np.inf)
    return q_nu.argmax(-1).astype(np.int64)
