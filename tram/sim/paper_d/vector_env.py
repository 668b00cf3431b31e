"""Native batched gymnasium environment of the Paper D intersection (same-step autoreset)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from tram.sim.batch_env import BatchVecEnv
from tram.sim.layout import ObservationLayout

from .core import IntersectionSim
from .outcomes import Outcome
from .params import IntersectionParams

OBS_BOUND = 1000.0  # |every feature| stays far below this (positions <= 100 m, noise sigma 2 m)


def observation_space(layout: ObservationLayout) -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(layout.dim,), dtype=np.float32)


class IntersectionVecEnv(BatchVecEnv):
    """E intersection environments stepped together as arrays.

    IntersectionVecEnv(params=None, num_envs=1, seed=0, observation="observed",
    backend="auto", **overrides); params an IntersectionParams or a dict of its fields.
    Observation (E, 4 + N*F) float32: ego [p_goal, p_int, v_ego, t_stop], then N car slots
    sorted nearest first, [p_hat, v_hat] (observation="observed", D.12) or
    [p, v, zeta_tw, zeta_yd] ("oracle", D.11); absent slots are -1. Actions (E,) in
    {0 = take way, 1 = yield}. A finished episode is reset in the same step: the returned
    observation starts the next episode, info["final_obs"] holds the last observation of the
    finished one. Episode indices: slot i starts episode i; finished slots take the next
    indices in slot order. Each episode is a function of (seed, episode index) only.

    info (every key an array with leading axis E):
      outcome (int8, Outcome code, 0 while running), episode_index, episode_time (s),
      episode_return, episode_steps: of the episode this step belonged to;
      oracle_obs, car_mask (E,N), car_id (E,N), intention (E,N; 0 take way, 1 yield, -1
      absent), next_episode_index: aligned with the *returned* observation;
      final_obs, final_oracle_obs: the transition's next observation (the final one where
      the episode ended, else equal to obs); _final_obs / new_episode: where it ended.
    """

    params_type = IntersectionParams
    sim_type = IntersectionSim
    outcomes = Outcome
    final_keys = ("oracle_obs",)

    def single_spaces(self) -> tuple[spaces.Box, spaces.Discrete]:
        return observation_space(self.layout), spaces.Discrete(2)

    def observe(self, idx: np.ndarray | None = None):
        obs, oracle, mask, ids, intention = self.sim.observe(idx)
        return obs, {"oracle_obs": oracle, "car_mask": mask, "car_id": ids, "intention": intention}

    def check_actions(self, actions) -> np.ndarray:
        actions = np.asarray(actions).astype(np.int64).reshape(self.num_envs)
        if ((actions < 0) | (actions > 1)).any():
            raise ValueError("actions must be 0 (take way) or 1 (yield)")
        return actions
