"""Uniform experience replay (Lin 1992; Algorithm 5 lines 14-15), preallocated and vectorized."""

from __future__ import annotations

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
    """Circular buffer of `capacity` transitions; the oldest are overwritten first."""

    def __init__(self, capacity: int, obs_dim: int, n_actions: int | None = None):
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.next_mask = np.ones((capacity, n_actions), bool) if n_actions else None
        self.pos = 0  # next slot to write
        self.size = 0
        self.added = 0  # transitions ever added

    def __len__(self) -> int:
        return self.size

    def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None) -> None:
        """Add E transitions at once (one per environment of a lockstep batch step)."""
        n = len(action)
        if n == 0:
            return
        start = 0
        if n > self.capacity:  # only the newest `capacity` survive
            start = n - self.capacity
            self.pos = (self.pos + start) % self.capacity
            self.added += start
        idx = (self.pos + np.arange(n - start)) % self.capacity
        self.obs[idx] = obs[start:]
        self.next_obs[idx] = next_obs[start:]
        self.action[idx] = action[start:]
        self.reward[idx] = reward[start:]
        self.terminated[idx] = terminated[start:]
        if self.next_mask is not None:
            self.next_mask[idx] = True if next_mask is None else next_mask[start:]
        self.pos = int((self.pos + n - start) % self.capacity)
        self.size = min(self.size + n - start, self.capacity)
        self.added += n - start

    def sample(self, batch_size: int, rng: np.random.Generator) -> ReplayBatch:
        """Uniform sample with replacement of `batch_size` stored transitions."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return ReplayBatch(
            obs=self.obs[idx],
            action=self.action[idx],
            reward=self.reward[idx],
            next_obs=self.next_obs[idx],
            terminated=self.terminated[idx],
            next_mask=None if self.next_mask is None else self.next_mask[idx],
        )
