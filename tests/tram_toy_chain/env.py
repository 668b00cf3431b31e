"""The Chain MDP as an env kind, vectorized over a batch of chains (numpy only).

States 0..n-1; action 0 moves one state forward (reward 0, or `end_reward` staying at the
last state), action 1 returns to state 0 (reward `back_reward`); with probability `slip` the
other action happens. An episode ends after `horizon` decisions: a truncation named "horizon".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import IntEnum

import numpy as np
from gymnasium import spaces

from tram.contract.envs import EnvKind, OutcomeSpec, register_env_kind
from tram.contract.plugins import rng_tags
from tram.sim import rng
from tram.sim.batch_env import BatchOfOneEnv, BatchVecEnv

TAGS = rng_tags("toy-chain", 15, ("slip",))


@dataclass(frozen=True)
class ChainParams:
    n_states: int = 5
    slip: float = 0.2
    horizon: int = 20
    end_reward: float = 10.0
    back_reward: float = 2.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.slip <= 1.0 or self.n_states < 2 or self.horizon < 1:
            raise ValueError("slip must be in [0, 1], n_states >= 2 and horizon >= 1")

    @classmethod
    def from_dict(cls, values: dict) -> ChainParams:
        return cls(**values)

    def to_dict(self) -> dict:
        return asdict(self)

    def model(self) -> tuple[np.ndarray, np.ndarray]:
        """(P[s, a, s'], R[s, a]) of the true MDP: the ceiling that regret is measured from."""
        n, p = self.n_states, self.slip
        P = np.zeros((n, 2, n))
        R = np.zeros((n, 2))
        for s in range(n):
            fwd = min(s + 1, n - 1)
            r_fwd = self.end_reward if s == n - 1 else 0.0
            P[s, 0, fwd] += 1 - p
            P[s, 0, 0] += p
            P[s, 1, 0] += 1 - p
            P[s, 1, fwd] += p
            R[s, 0] = (1 - p) * r_fwd + p * self.back_reward
            R[s, 1] = (1 - p) * self.back_reward + p * r_fwd
        return P, R


class ChainOutcome(IntEnum):
    NONE = 0
    HORIZON = 1

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass
class ChainState:
    state: np.ndarray
    steps: np.ndarray
    substep: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray


class ChainSim:
    """E chains as arrays; a draw is a function of (seed, episode, step) only."""

    def __init__(self, params: ChainParams, num_envs: int, seed: int, observation: str, backend):
        self.params, self.num_envs, self.seed, self.backend = params, num_envs, seed, "numpy"
        self.layout = params.n_states  # a flat one-hot observation of this size
        z = np.zeros(num_envs, np.int64)
        self.state = ChainState(z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(num_envs))

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        s = self.state
        s.state[env], s.steps[env], s.substep[env] = 0, 0, 0
        s.ep_index[env], s.ep_return[env] = episodes, 0.0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, s = self.params, self.state
        keys = rng.episode_key(self.seed, s.ep_index)
        slipped = rng.uniform(keys, TAGS["slip"], s.steps, 0) < p.slip
        a = np.where(slipped, 1 - actions, actions)
        last = s.state == p.n_states - 1
        reward = np.where(a == 0, np.where(last, p.end_reward, 0.0), p.back_reward)
        s.state = np.where(a == 0, np.minimum(s.state + 1, p.n_states - 1), 0)
        s.steps += 1
        s.ep_return += reward
        outcome = np.where(s.steps >= p.horizon, ChainOutcome.HORIZON, ChainOutcome.NONE)
        return outcome.astype(np.int8), reward


class ChainVecEnv(BatchVecEnv):
    params_type = ChainParams
    sim_type = ChainSim
    outcomes = ChainOutcome
    truncations = (ChainOutcome.HORIZON,)

    def single_spaces(self):
        n = self.params.n_states
        return spaces.Box(0.0, 1.0, (n,), np.float32), spaces.Discrete(2)

    def observe(self, idx=None):
        st = self.sim.state.state if idx is None else self.sim.state.state[idx]
        return np.eye(self.params.n_states, dtype=np.float32)[st], {}


class ChainEnv(BatchOfOneEnv):
    vector_env = ChainVecEnv


def _resolve(params: dict) -> dict:
    return ChainParams.from_dict(params).to_dict()


CHAIN = register_env_kind(
    EnvKind(
        name="toy-chain",
        description="Chain MDP (Dearden et al.), 5 states and 2 actions with slip",
        resolve=_resolve,
        make_vec=lambda params, n, seed, obs: ChainVecEnv(
            ChainParams.from_dict(params), num_envs=n, seed=seed, observation=obs
        ),
        layout=lambda params, obs: ChainParams.from_dict(params).n_states,
        outcomes=OutcomeSpec(codes={1: "horizon"}, success=(), terminal=()),
        observations={"onehot": "the state, one-hot"},
        time_unit="steps",
    )
)
