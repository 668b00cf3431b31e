"""Native batched gymnasium environment of the Paper C intersection (same-step autoreset)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from tram.sim.batch_env import BatchVecEnv

from .core import PaperCSim
from .outcomes import PaperCOutcome
from .params import PaperCParams

RAW_BOUND = 1000.0  # |raw feature| stays far below this (positions < 100 m, |a| <= 10 m/s^2)
#: extra per-episode values reported in info["episode_values"] for finished episodes
EPISODE_VALUES = ("fallback_steps",)


def observation_space(prm: PaperCParams, mode: str) -> spaces.Box:
    n = 3 + 6 * prm.n_obs_cars
    bound = 1.0 if mode == "observed" else RAW_BOUND
    return spaces.Box(-bound, bound, shape=(n,), dtype=np.float32)


class PaperCVecEnv(BatchVecEnv):
    """E Paper C intersections (single or bidirectional crossing per episode) stepped together.

    Observation (E, 3 + 6N) float32: eq. C.7 normalised to [-1, 1] ("observed", default) or
    in metres and seconds ("raw"); layout in observation.py, empty slots -1. Actions (E,):
    0 take way, 1 give way, 2 + j follow the car in slot j (j < N), and `fallback_action`
    (= 2 + N = 6) for a_safe (Sect. 3.3), which lies outside the learner's action space.
    A finished episode is reset in the same step: info["final_obs"] holds its last observation.
    The timeout (tau_max) is reported as truncated (terminated False), outcome "timeout", so a
    learner can drop that last transition (Sect. 3.5). Each episode is a function of
    (seed, episode index) only; slot i starts episode i, finished slots take the next indices
    in slot order.

    info (arrays with leading axis E): outcome (int8, PaperCOutcome, 0 while running),
    episode_index, episode_time (s), episode_return, episode_steps, fallback_steps and
    episode_values {"fallback_steps"}: of the episode this step belonged to; action_mask (E, 6),
    car_mask, stopping (1 stops, 0 drives through, -1 absent), bidirectional, next_episode_index:
    aligned with the returned observation; final_obs, final_action_mask: with the transition's
    next observation (the final one where the episode ended); _final_obs / new_episode: where
    it ended.
    """

    params_type = PaperCParams
    sim_type = PaperCSim
    outcomes = PaperCOutcome
    episode_values = EPISODE_VALUES
    final_keys = ("action_mask",)

    def __init__(
        self,
        params: PaperCParams | Mapping[str, Any] | None = None,
        num_envs: int = 1,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
        **overrides: Any,
    ) -> None:
        super().__init__(params, num_envs, seed, observation, backend, **overrides)
        self.fallback_action = self.params.fallback_action

    def single_spaces(self) -> tuple[spaces.Box, spaces.Discrete]:
        return (
            observation_space(self.params, self.observation_mode),
            spaces.Discrete(self.params.n_actions),
        )

    def observe(self, idx: np.ndarray | None = None):
        obs, mask, action_mask, _, stopping = self.sim.observe(idx)
        bidir = self.sim.state.bidir
        return obs, {
            "action_mask": action_mask,
            "car_mask": mask,
            "stopping": stopping,
            "bidirectional": bidir.copy() if idx is None else bidir[idx],
        }
