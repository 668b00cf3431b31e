"""The agent interface shared by scripted, learned and belief-based policies.

Every agent acts on a *batch* of environments at once: observations arrive as an array of
shape (E, obs_dim) and actions leave as an int array of shape (E,). Agents that keep state
per environment (a particle filter, an LSTM) are told which slots started a new episode.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Agent(Protocol):
    """A batched policy.

    `observation` says which observation the agent consumes: "observed" is the noisy
    observation of eq. D.12, "oracle" the true state with intentions of eq. D.11.
    """

    name: str
    observation: str

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Forget per-environment state in the slots where `new_episode` (bool, (E,)) is set."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Return one action per environment, int64 of shape (E,)."""
