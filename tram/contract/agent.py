"""The agent interface shared by scripted, learned and belief-based policies.

Every agent acts on a *batch* of environments at once: observations arrive as an array of
shape (E, obs_dim) and actions leave as what the env kind's action space holds
(`EnvKind.actions`): an int array of shape (E,) for "discrete", a float array of shape (E, m)
for "box" (an LQR's or any controller's input vector). Agents that keep state per environment
(a particle filter, an LSTM) are told which slots started a new episode.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Agent(Protocol):
    """A batched policy.

    `observation` names the env kind's observation variant the agent consumes (Paper D:
    "observed" is the noisy observation of eq. D.12, "oracle" the true state of eq. D.11);
    the runner builds the environment for that variant.

    Optional hooks, looked up with getattr by the runner:
      `episode_values(done, info) -> {name: (E,) float array}`: extra per-episode values of
        the episodes that finished in this step (slots where `done` is set), read before
        `reset`; e.g. Paper C's "fallback used". Names are declared by the agent kind.
      `metrics() -> [(step, name, value)]`: rows for the metrics table after an evaluation.
    """

    name: str
    observation: str

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Forget per-environment state in the slots where `new_episode` (bool, (E,)) is set."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Return one action per environment: int64 (E,) for discrete actions, float (E, m)
        for box actions."""
