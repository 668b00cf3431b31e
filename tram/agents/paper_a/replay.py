"""Sequence replay for the DRQN (§5.4; Lample & Chaplot 2017; Hausknecht & Stone 2015).

The buffer keeps each environment's transitions in time order: row t holds the transition of
every environment at batch step t (obs, action, reward, next_obs, terminated, next action
mask) and whether obs is the first of its episode. A sample is `batch_size` windows of
`seq_len` consecutive rows of one environment, ending at a uniformly drawn stored transition:

    obs    (B, seq_len + 1, D)   o_{t-L+1}, ..., o_t and o'_t (the successor of the last)
    reset  (B, seq_len + 1)      zero the LSTM state before this step
    action, reward, terminated, next_mask: of the last transition only (the loss's)

The first seq_len - 1 steps only build the LSTM's state; the loss is on the last. A window
never crosses an episode boundary: where the window's episode starts inside it (or the rows
before are not stored yet), `reset` is set there, so the state at and after that step depends
on that episode's steps only: a window that would start before its episode is padded with a
zero state at the episode's first step, never fed the previous episode. Transitions near an
episode's start are sampled like any other (with fewer warm-up steps), none is skipped.

`capacity` counts the transitions that may end a window (the newest ceil(capacity / E) rows);
seq_len - 1 rows more are kept for the warm-up of the oldest. `members=K` gives K buffers in
one, as `tram.agents.dqn.replay.ReplayBuffer` does (arrays with a leading member axis, one
index stream per member).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass
class SequenceBatch:
    """Sampled windows; the leading axes are (B,) or (K, B) with members."""

    obs: np.ndarray  # (.., B, L + 1, D) float32: the window's observations, then o' of the last
    reset: np.ndarray  # (.., B, L + 1) bool: the LSTM state is zeroed before these steps
    action: np.ndarray  # (.., B) int64, of the last transition
    reward: np.ndarray  # (.., B) float32
    terminated: np.ndarray  # (.., B) float32, 1 = no bootstrap (truncation stores 0)
    next_mask: np.ndarray | None = None  # (.., B, A) bool, available actions in o'


class SequenceReplay:
    """Circular buffer of rows (one transition per environment each), sampled as windows."""

    _ARRAYS = ("obs", "next_obs", "action", "reward", "terminated", "start", "next_mask")

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        num_envs: int,
        seq_len: int = 4,
        n_actions: int | None = None,
        members: int | None = None,
    ):
        if capacity < 1 or num_envs < 1 or seq_len < 1:
            raise ValueError("capacity, num_envs and seq_len must be >= 1")
        self.num_envs, self.seq_len, self.members = int(num_envs), int(seq_len), members
        self.end_rows = -(-int(capacity) // self.num_envs)  # rows whose transitions end windows
        self.rows = self.end_rows + self.seq_len - 1  # and the warm-up rows of the oldest
        lead = () if members is None else (int(members),)
        R, E = self.rows, self.num_envs
        self.obs = np.zeros(lead + (R, E, obs_dim), np.float32)
        self.next_obs = np.zeros(lead + (R, E, obs_dim), np.float32)
        self.action = np.zeros(lead + (R, E), np.int64)
        self.reward = np.zeros(lead + (R, E), np.float32)
        self.terminated = np.zeros(lead + (R, E), np.float32)
        self.start = np.zeros(lead + (R, E), bool)  # obs is the first of its episode
        self.next_mask = np.ones(lead + (R, E, n_actions), bool) if n_actions else None
        self._starts = np.ones(lead + (E,), bool)  # whether the next row's obs start episodes
        self.pos = 0  # next row to write
        self.size = 0  # rows stored
        self.added = 0  # rows ever added

    def __len__(self) -> int:
        """Transitions a window may end at (per member)."""
        return min(self.size, self.end_rows) * self.num_envs

    def _rows(self, i):
        return i if self.members is None else (slice(None), i)

    def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None) -> int:
        """Add one batch step: every environment's transition, (E, ..) or (K, E, ..) with
        members. Returns the row written. Which obs start episodes comes from the last
        `episodes_done` (all of them for the first row)."""
        if np.shape(action)[-1] != self.num_envs:
            raise ValueError(
                f"a sequence replay stores all {self.num_envs} environments' transitions of a "
                f"batch step in order, got {np.shape(action)[-1]}"
            )
        at = self._rows(self.pos)
        self.obs[at] = obs
        self.next_obs[at] = next_obs
        self.action[at] = action
        self.reward[at] = reward
        self.terminated[at] = terminated
        self.start[at] = self._starts
        if self.next_mask is not None:
            self.next_mask[at] = True if next_mask is None else np.asarray(next_mask, bool)
        self._starts = np.zeros_like(self._starts)
        row = self.pos
        self.pos = (self.pos + 1) % self.rows
        self.size = min(self.size + 1, self.rows)
        self.added += 1
        return row

    def episodes_done(self, done: np.ndarray) -> None:
        """The environments whose episode ended in the step just added (terminated or
        truncated): their next obs start new episodes."""
        self._starts = np.asarray(done, bool).reshape(self._starts.shape).copy()

    def sample(
        self, batch_size: int, rng: np.random.Generator | Sequence[np.random.Generator]
    ) -> SequenceBatch:
        """`batch_size` windows ending at uniformly drawn transitions, with replacement (per
        member; one generator per member draws that member's indices)."""
        n = len(self)
        if n == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if self.members is None:
            return self.gather(rng.integers(0, n, size=batch_size))
        if isinstance(rng, np.random.Generator):
            return self.gather(rng.integers(0, n, size=(self.members, batch_size)))
        return self.gather(np.stack([r.integers(0, n, size=batch_size) for r in rng]))

    def gather(self, idx: np.ndarray) -> SequenceBatch:
        """The windows ending at transition `idx` (age * E + env: age 0 is the newest row),
        (B,) or (K, B)."""
        L, E = self.seq_len, self.num_envs
        age, env = np.divmod(np.asarray(idx), E)
        ages = age[..., None] + np.arange(L - 1, -1, -1)  # (.., B, L): oldest step first
        rows = (self.pos - 1 - ages) % self.rows
        envs = np.broadcast_to(env[..., None], rows.shape)
        if self.members is None:
            at, last = (rows, envs), (rows[..., -1], env)
        else:
            k = np.arange(self.members).reshape(-1, 1, 1)
            at, last = (k, rows, envs), (k[..., 0], rows[..., -1], env)
        stored = ages < self.size  # rows not written yet (or overwritten) are not the episode's
        first = stored & ~np.concatenate([np.zeros_like(stored[..., :1]), stored[..., :-1]], -1)
        reset = stored & (self.start[at] | first)
        obs = np.concatenate([self.obs[at], self.next_obs[last][..., None, :]], -2)
        return SequenceBatch(
            obs=obs,
            reset=np.concatenate([reset, np.zeros_like(reset[..., :1])], -1),
            action=self.action[last],
            reward=self.reward[last],
            terminated=self.terminated[last],
            next_mask=None if self.next_mask is None else self.next_mask[last],
        )

    # --- resumable training --------------------------------------------------------------------

    def state_dict(self) -> dict:
        arrays = {a: getattr(self, a).copy() for a in self._ARRAYS if getattr(self, a) is not None}
        return {"pos": self.pos, "size": self.size, "added": self.added, **arrays}

    def load_state_dict(self, state: dict) -> None:
        """The saved rows; the next row starts every environment's episode (a resumed training
        begins fresh episodes)."""
        for a in self._ARRAYS:
            if getattr(self, a) is not None:
                getattr(self, a)[...] = state[a]
        self.pos, self.size, self.added = int(state["pos"]), int(state["size"]), int(state["added"])
        self._starts = np.ones_like(self._starts)
