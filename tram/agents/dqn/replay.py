"""Uniform experience replay (Lin 1992; Algorithm 5 lines 14-15), preallocated and vectorized."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass
class ReplayBatch:
    """A sampled mini-batch; `next_mask` (B, A) bool is None unless the buffer stores masks."""

    obs: np.ndarray  # (B, D) float32
    action: np.ndarray  # (B,) int64
    reward: np.ndarray  # (B,) float32
    next_obs: np.ndarray  # (B, D) float32, the true successor (final obs of a finished episode)
    terminated: np.ndarray  # (B,) float32, 1 = no bootstrap (truncation stores 0)
    next_mask: np.ndarray | None = None  # (B, A) bool, available actions in next_obs


class ReplayBuffer:
    """Circular buffer of `capacity` transitions; the oldest are overwritten first.

    `members=K` gives K buffers in one (every array has a leading member axis): the runs of a
    seed group each store their own environments' transitions, K at each slot, and each
    member samples its own indices (`sample` draws (K, B)).
    """

    def __init__(
        self, capacity: int, obs_dim: int, n_actions: int | None = None, members: int | None = None
    ):
        self.capacity = int(capacity)
        self.members = members
        lead = () if members is None else (int(members),)
        self.obs = np.zeros(lead + (capacity, obs_dim), np.float32)
        self.next_obs = np.zeros(lead + (capacity, obs_dim), np.float32)
        self.action = np.zeros(lead + (capacity,), np.int64)
        self.reward = np.zeros(lead + (capacity,), np.float32)
        self.terminated = np.zeros(lead + (capacity,), np.float32)
        self.next_mask = np.ones(lead + (capacity, n_actions), bool) if n_actions else None
        self.pos = 0  # next slot to write
        self.size = 0
        self.added = 0  # transitions ever added

    def __len__(self) -> int:
        return self.size

    _ARRAYS = ("obs", "next_obs", "action", "reward", "terminated", "next_mask")

    def state_dict(self) -> dict:
        """The filled part of the buffer and its cursor (for resumable training)."""
        n = self.size
        fill = slice(0, n) if self.members is None else (slice(None), slice(0, n))
        arrays = {
            a: getattr(self, a)[fill].copy() for a in self._ARRAYS if getattr(self, a) is not None
        }
        return {"pos": self.pos, "size": self.size, "added": self.added, **arrays}

    def load_state_dict(self, state: dict) -> None:
        n = int(state["size"])
        fill = slice(0, n) if self.members is None else (slice(None), slice(0, n))
        for a in self._ARRAYS:
            if getattr(self, a) is not None:
                getattr(self, a)[fill] = state[a]
        self.pos, self.size, self.added = int(state["pos"]), n, int(state["added"])

    def _slots(self, i):
        """Index of slots `i` in every member's buffer (slots are the last-but-data axis)."""
        return i if self.members is None else (slice(None), i)

    def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None) -> np.ndarray:
        """Add E transitions at once (one per environment of a lockstep batch step).

        With members every argument is (K, E, ..). Returns the slots written (the newest
        `capacity` of the E when E exceeds it).
        """
        n = np.shape(action)[-1]
        if n == 0:
            return np.zeros(0, np.int64)
        start = 0
        if n > self.capacity:  # only the newest `capacity` survive
            start = n - self.capacity
            self.pos = (self.pos + start) % self.capacity
            self.added += start
        idx = (self.pos + np.arange(n - start)) % self.capacity
        at, new = self._slots(idx), self._slots(slice(start, None))
        self.obs[at] = np.asarray(obs)[new]
        self.next_obs[at] = np.asarray(next_obs)[new]
        self.action[at] = np.asarray(action)[new]
        self.reward[at] = np.asarray(reward)[new]
        self.terminated[at] = np.asarray(terminated)[new]
        if self.next_mask is not None:
            self.next_mask[at] = True if next_mask is None else np.asarray(next_mask)[new]
        self.pos = int((self.pos + n - start) % self.capacity)
        self.size = min(self.size + n - start, self.capacity)
        self.added += n - start
        return idx

    def sample(
        self, batch_size: int, rng: np.random.Generator | Sequence[np.random.Generator]
    ) -> ReplayBatch:
        """Uniform sample with replacement of `batch_size` stored transitions (per member).

        With members, `rng` may be one generator per member: member k's indices then come from
        its own stream, the draw a run of its own makes.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if self.members is None:
            return self.gather(rng.integers(0, self.size, size=batch_size))
        if isinstance(rng, np.random.Generator):
            return self.gather(rng.integers(0, self.size, size=(self.members, batch_size)))
        return self.gather(np.stack([r.integers(0, self.size, size=batch_size) for r in rng]))

    def gather(self, idx: np.ndarray) -> ReplayBatch:
        """The transitions at slots `idx`: (B,), or (K, B) with member k's from buffer k."""
        at = idx if self.members is None else (np.arange(self.members)[:, None], idx)
        return ReplayBatch(
            obs=self.obs[at],
            action=self.action[at],
            reward=self.reward[at],
            next_obs=self.next_obs[at],
            terminated=self.terminated[at],
            next_mask=None if self.next_mask is None else self.next_mask[at],
        )
