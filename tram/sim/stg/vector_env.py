"""Native batched gymnasium environment of the STG intersection (same-step autoreset)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from tram.sim.batch_env import BatchVecEnv

from .core import STGSim
from .outcomes import STGOutcome
from .params import STGParams

RAW_BOUND = 1000.0  # |raw feature| stays far below this (positions < 200 m, |a| <= a_max)
#: extra per-episode values reported in info["episode_values"] for finished episodes
EPISODE_VALUES = ("invalid_actions",)


def observation_space(prm: STGParams, mode: str) -> spaces.Box:
    n = 4 + prm.n_actions + 5 * prm.n_obs_cars
    bound = 1.0 if mode == "observed" else RAW_BOUND
    return spaces.Box(-bound, bound, shape=(n,), dtype=np.float32)


class STGVecEnv(BatchVecEnv):
    """E STG intersections (Paper A; single or double crossing, Paper B Fig. 5) stepped
    together.

    Observation (E, 4 + 6 + 5 N) float32 (N = n_obs_cars = 4: 30): eq. A.5 scaled by sight
    range, v_max and a_max and clipped to [-1, 1] ("observed", default) or in metres and
    seconds ("raw"); layout in observation.py, cars that are not there -1. Actions (E,) in
    Discrete(6): 0 keep set speed (alpha_1), 1 stop in front of the intersection (alpha_2),
    2 + j keep distance to car j + 1 (alpha_3..alpha_6). Choosing a car that is not there runs
    alpha_1, with reward -1 where invalid_action = "penalty" (Paper A), without where "mask"
    (Paper B: mask with info["action_mask"]). A finished episode is reset in the same step:
    info["final_obs"] holds its last observation. The timeout tau_m is reported as truncated
    (outcome "timeout"). Each episode is a function of (seed, episode index) only.

    info (arrays with leading axis E): outcome (int8, STGOutcome, 0 while running),
    episode_index, episode_time (s), episode_return, episode_steps, invalid_actions and
    episode_values {"invalid_actions"}: of the episode this step belonged to; action_mask
    (E, 6) (True: valid), car_mask (cars that are there), intention (hidden: 0 take way,
    1 give way, 2 cautious, -1 not there), next_episode_index: aligned with the returned
    observation; final_obs, final_action_mask: with the transition's next observation (the
    final one where the episode ended); _final_obs / new_episode: where it ended.
    """

    params_type = STGParams
    sim_type = STGSim
    outcomes = STGOutcome
    episode_values = EPISODE_VALUES
    final_keys = ("action_mask",)

    def __init__(
        self,
        params: STGParams | Mapping[str, Any] | None = None,
        num_envs: int = 1,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
        **overrides: Any,
    ) -> None:
        super().__init__(params, num_envs, seed, observation, backend, **overrides)

    def single_spaces(self) -> tuple[spaces.Box, spaces.Discrete]:
        return (
            observation_space(self.params, self.observation_mode),
            spaces.Discrete(self.params.n_actions),
        )

    def observe(self, idx: np.ndarray | None = None):
        obs, visible, action_mask, intention = self.sim.observe(idx)
        return obs, {"action_mask": action_mask, "car_mask": visible, "intention": intention}
