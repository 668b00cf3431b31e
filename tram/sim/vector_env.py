"""Native batched gymnasium environment of the Paper D intersection (same-step autoreset)."""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .core import IntersectionSim
from .observation import ObservationLayout
from .outcomes import Outcome
from .params import IntersectionParams


def make_params(params: IntersectionParams | Mapping[str, Any] | None, overrides: Mapping[str, Any]) -> IntersectionParams:
    """IntersectionParams from an instance, a dict of overrides, or None, plus keyword overrides."""
    if params is None:
        base: dict[str, Any] = {}
    elif isinstance(params, IntersectionParams):
        base = params.to_dict()
    else:
        base = dict(params)
    return IntersectionParams.from_dict({**base, **overrides})


OBS_BOUND = 1000.0  # |every feature| stays far below this (positions <= 100 m, noise sigma 2 m)


def observation_space(layout: ObservationLayout) -> spaces.Box:
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(layout.dim,), dtype=np.float32)


class IntersectionVecEnv(gym.vector.VectorEnv):
    """E intersection environments stepped together as arrays.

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

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, params: IntersectionParams | Mapping[str, Any] | None = None, num_envs: int = 1,
                 seed: int = 0, observation: str = "observed", backend: str = "auto", **overrides: Any) -> None:
        overrides.pop("max_episode_steps", None)  # set by gymnasium.make_vec from the spec
        self.params = make_params(params, overrides)
        self.sim = IntersectionSim(self.params, num_envs, seed, observation, backend)
        self.num_envs = self.sim.num_envs
        self.layout = self.sim.layout
        self.observation_mode = observation
        self.single_observation_space = observation_space(self.layout)
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._next_episode = 0
        self._needs_reset = True

    @property
    def backend(self) -> str:
        return self.sim.backend

    # ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start new episodes in every slot. A seed restarts the episode counter at 0
        (options={"episode_start": k} starts it at k); without one the counter continues."""
        if seed is not None:
            self.sim.seed = int(seed)
            self._next_episode = 0
        if options and "episode_start" in options:
            self._next_episode = int(options["episode_start"])
        E = self.num_envs
        eps = self._next_episode + np.arange(E, dtype=np.int64)
        self._next_episode += E
        self.sim.reset_slots(np.arange(E), eps)
        self._needs_reset = False
        obs, oracle, mask, ids, intention = self.sim.observe()
        s = self.sim.state
        info = {
            "outcome": np.zeros(E, dtype=np.int8),
            "episode_index": s.ep_index.copy(),
            "episode_time": np.zeros(E),
            "episode_return": np.zeros(E),
            "episode_steps": np.zeros(E, dtype=np.int64),
            "oracle_obs": oracle, "car_mask": mask, "car_id": ids, "intention": intention,
            "next_episode_index": s.ep_index.copy(),
            "final_obs": obs.copy(), "final_oracle_obs": oracle.copy(),
            "_final_obs": np.zeros(E, dtype=bool), "new_episode": np.ones(E, dtype=bool),
        }
        return obs, info

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        E = self.num_envs
        actions = np.asarray(actions).astype(np.int64).reshape(E)
        if ((actions < 0) | (actions > 1)).any():
            raise ValueError("actions must be 0 (take way) or 1 (yield)")
        s = self.sim.state
        ep_index = s.ep_index.copy()
        outcome, reward = self.sim.step(actions)
        s = self.sim.state
        dt = self.params.dt_physics
        episode_time = s.substep * dt
        episode_return = s.ep_return.copy()
        episode_steps = s.steps.copy()
        done = outcome != 0
        idx = np.nonzero(done)[0]
        if idx.size:
            f_obs, f_oracle = self.sim.observe(idx)[:2]
            eps = self._next_episode + np.arange(idx.size, dtype=np.int64)
            self._next_episode += idx.size
            self.sim.reset_slots(idx, eps)
        obs, oracle, mask, ids, intention = self.sim.observe()
        final_obs, final_oracle = obs.copy(), oracle.copy()
        if idx.size:
            final_obs[idx], final_oracle[idx] = f_obs, f_oracle
        terminated = done & (outcome != Outcome.TIMEOUT)
        truncated = outcome == Outcome.TIMEOUT
        info = {
            "outcome": outcome, "episode_index": ep_index, "episode_time": episode_time,
            "episode_return": episode_return, "episode_steps": episode_steps,
            "oracle_obs": oracle, "car_mask": mask, "car_id": ids, "intention": intention,
            "next_episode_index": self.sim.state.ep_index.copy(),
            "final_obs": final_obs, "final_oracle_obs": final_oracle,
            "_final_obs": done, "new_episode": done.copy(),
        }
        return obs, reward.astype(np.float64), terminated, truncated, info
