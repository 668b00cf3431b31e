"""Bootstrapped experience replay of Ensemble RPF (Paper C, Algorithm 2 lines 11-14).

Each new experience joins member k's replay m_k with probability p_add, drawn independently
for every member when the experience is stored; member k's mini-batch is drawn uniformly from
m_k only. As the paper suggests ("the replay memory can be designed in such a way that it uses
negligible more memory than a shared buffer"), the experiences are stored once, in a shared
circular `ReplayBuffer`; m_k is a ring of slot indices into it, oldest first. The shared store
overwrites its oldest experience first, so whatever it evicts is the oldest entry of every m_k
that admitted it: eviction only moves each ring's start. `replay_size` is the capacity of the
shared store (see docs/assumptions.md).
"""

from __future__ import annotations

import numpy as np

from tram.agents.dqn.replay import ReplayBatch, ReplayBuffer


class BootstrapReplay:
    """A shared store of `capacity` experiences and K bootstrap subsets of it."""

    def __init__(
        self, capacity: int, obs_dim: int, members: int, p_add: float, n_actions: int | None = None
    ):
        self.store = ReplayBuffer(capacity, obs_dim, n_actions)
        self.members = int(members)
        self.p_add = float(p_add)
        self.admitted = np.zeros((capacity, members), bool)  # who admitted each slot's experience
        self.ring = np.zeros((members, capacity), np.int64)  # member k's slots, from start[k] on
        self.start = np.zeros(members, np.int64)
        self.count = np.zeros(members, np.int64)  # |m_k|

    def __len__(self) -> int:
        return len(self.store)

    def add_batch(
        self,
        obs,
        action,
        reward,
        next_obs,
        terminated,
        rng: np.random.Generator,
        next_mask=None,
        admit: np.ndarray | None = None,
    ) -> None:
        """Store E experiences; each joins m_k with probability p_add (or as `admit` (E, K) says).

        `rng` draws the admissions; it may be None when `admit` is given.
        """
        C, K = self.store.capacity, self.members
        size_before = len(self.store)
        slots = self.store.add_batch(obs, action, reward, next_obs, terminated, next_mask)
        n = len(slots)
        if admit is None:
            admit = rng.random((n, K)) < self.p_add
        else:
            admit = np.asarray(admit, bool)[len(admit) - n :]
        # evict: overwritten slots held the oldest experiences, the first entries of each ring
        drop = self.admitted[slots[slots < size_before]].sum(0)
        self.start = (self.start + drop) % C
        self.count -= drop
        # admit: append each new slot to the rings of the members that drew it, in storage order
        self.admitted[slots] = admit
        e, k = np.nonzero(admit)
        rank = np.cumsum(admit, axis=0)[e, k] - 1
        self.ring[k, (self.start[k] + self.count[k] + rank) % C] = slots[e]
        self.count += admit.sum(0)

    def member_slots(self, k: int) -> np.ndarray:
        """The store slots of m_k, oldest first."""
        return self.ring[k, (self.start[k] + np.arange(self.count[k])) % self.store.capacity]

    def sample(self, batch_size: int, rng: np.random.Generator) -> ReplayBatch:
        """Member k's batch_size experiences, uniform with replacement from m_k: (K, B, ..)."""
        if (self.count == 0).any():
            empty = np.flatnonzero(self.count == 0).tolist()
            raise ValueError(
                f"members {empty} have admitted no experience yet; raise learning_starts"
            )
        j = rng.integers(0, self.count[:, None], size=(self.members, batch_size))
        pos = (self.start[:, None] + j) % self.store.capacity
        return self.store.gather(self.ring[np.arange(self.members)[:, None], pos])
