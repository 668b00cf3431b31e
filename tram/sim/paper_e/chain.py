"""Chain (Dearden et al. 1998), Paper E §8: 5 states, 2 actions, slip probability p.

States 0..n-1, every episode starts in state 0. Action 0 ("forward") moves one state on
(reward 0), or stays at the last state with reward `end_reward` (10); action 1 ("back")
returns to state 0 with reward `back_reward` (2). With probability `slip` the other action
happens, and its reward is paid. A task of the family is its `slip` (Paper E varies
p in [0, 0.5]), or one slip per state (`slips`: tram's non-realisable Chain targets, off the
line of equal slips that the sources span; docs/assumptions.md). An episode ends after
`horizon` decisions: the truncation "horizon".
Observation "state": the state, one-hot (float32).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from gymnasium import spaces

from tram.contract.envs import FlatLayout
from tram.sim import rng
from tram.sim.batch_env import BatchOfOneEnv, BatchVecEnv

from .params import TaskParams, check_discrete
from .streams import T_E_CHAIN_SLIP

SLIP_RANGE = (0.0, 0.5)  # Paper E §8: "varying the slippage parameter p in [0.00, 0.50]"


@dataclass(frozen=True)
class ChainParams(TaskParams):
    slip: float = 0.2
    #: one slip probability per state (empty: `slip` in every state)
    slips: tuple[float, ...] = ()
    horizon: int = 20
    n_states: int = 5
    end_reward: float = 10.0
    back_reward: float = 2.0

    def __post_init__(self) -> None:
        self._check_types()
        if not SLIP_RANGE[0] <= self.slip <= SLIP_RANGE[1]:
            raise ValueError(f"slip must be in [{SLIP_RANGE[0]}, {SLIP_RANGE[1]}], got {self.slip}")
        if self.n_states < 2 or self.horizon < 1:
            raise ValueError("n_states must be >= 2 and horizon >= 1")
        slips = tuple(float(p) for p in self.slips)
        if slips and (
            len(slips) != self.n_states
            or not all(SLIP_RANGE[0] <= p <= SLIP_RANGE[1] for p in slips)
        ):
            raise ValueError(
                f"slips needs {self.n_states} values in [{SLIP_RANGE[0]}, {SLIP_RANGE[1]}], "
                f"got {list(slips)}"
            )
        object.__setattr__(self, "slips", slips)

    def slip_per_state(self) -> np.ndarray:
        """(n_states,) slip probabilities."""
        if self.slips:
            return np.asarray(self.slips, dtype=float)
        return np.full(self.n_states, float(self.slip))

    def model(self) -> tuple[np.ndarray, np.ndarray]:
        """The true tabular model: (P[s, a, s'], R[s, a]), R the expected reward."""
        return chain_model(self)


def chain_model(params: ChainParams) -> tuple[np.ndarray, np.ndarray]:
    """(P[s, a, s'], R[s, a]) of the Chain task `params` (expected rewards over the slip)."""
    n, slips = params.n_states, params.slip_per_state()
    P = np.zeros((n, 2, n))
    R = np.zeros((n, 2))
    for s in range(n):  # n is 5: a loop over the table, not a hot path
        p = slips[s]
        fwd = min(s + 1, n - 1)
        r_fwd = params.end_reward if s == n - 1 else 0.0
        P[s, 0, fwd] += 1 - p
        P[s, 0, 0] += p
        P[s, 1, 0] += 1 - p
        P[s, 1, fwd] += p
        R[s, 0] = (1 - p) * r_fwd + p * params.back_reward
        R[s, 1] = (1 - p) * params.back_reward + p * r_fwd
    return P, R


class ChainOutcome(IntEnum):
    NONE = 0
    HORIZON = 1

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass
class ChainState:
    state: np.ndarray  # int64 (E,)
    steps: np.ndarray
    substep: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray


class ChainSim:
    """E chains of one task as arrays; a slip is a function of (seed, episode, step) only."""

    def __init__(self, params: ChainParams, num_envs: int, seed: int, observation: str, backend):
        self.params, self.num_envs, self.seed, self.backend = params, int(num_envs), seed, "numpy"
        self.layout = layout(params)
        self._slip = params.slip_per_state()
        z = np.zeros(self.num_envs, np.int64)
        self.state = ChainState(z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(self.num_envs))

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        s = self.state
        s.state[env], s.steps[env], s.substep[env] = 0, 0, 0
        s.ep_index[env], s.ep_return[env] = episodes, 0.0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, s = self.params, self.state
        keys = rng.episode_key(self.seed, s.ep_index)
        slipped = rng.uniform(keys, T_E_CHAIN_SLIP, s.steps, 0) < self._slip[s.state]
        a = np.where(slipped, 1 - actions, actions)
        last = s.state == p.n_states - 1
        reward = np.where(a == 0, np.where(last, p.end_reward, 0.0), p.back_reward)
        s.state = np.where(a == 0, np.minimum(s.state + 1, p.n_states - 1), 0)
        s.steps += 1
        s.ep_return += reward
        outcome = np.where(s.steps >= p.horizon, ChainOutcome.HORIZON, ChainOutcome.NONE)
        return outcome.astype(np.int8), reward


def layout(params: ChainParams) -> FlatLayout:
    n = params.n_states
    return FlatLayout(n, tuple(f"state_{i}" for i in range(n)))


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

    def check_actions(self, actions):
        return check_discrete(actions, self.num_envs, 2)


class ChainEnv(BatchOfOneEnv):
    vector_env = ChainVecEnv
