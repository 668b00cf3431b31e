"""Native batched gymnasium environment of the Paper C intersection (same-step autoreset)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .core import PaperCSim
from .outcomes import PaperCOutcome
from .params import PaperCParams, make_params

RAW_BOUND = 1000.0  # |raw feature| stays far below this (positions < 100 m, |a| <= 10 m/s^2)
#: extra per-episode values reported in info["episode_values"] for finished episodes
EPISODE_VALUES = ("fallback_steps",)


def observation_space(prm: PaperCParams, mode: str) -> spaces.Box:
    n = 3 + 6 * prm.n_obs_cars
    bound = 1.0 if mode == "observed" else RAW_BOUND
    return spaces.Box(-bound, bound, shape=(n,), dtype=np.float32)


class PaperCVecEnv(gym.vector.VectorEnv):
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

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP,
                                          "render_modes": []}

    def __init__(self, params: PaperCParams | Mapping[str, Any] | None = None, num_envs: int = 1,
                 seed: int = 0, observation: str = "observed", backend: str = "auto",
                 **overrides: Any) -> None:
        overrides.pop("max_episode_steps", None)  # set by gymnasium.make_vec from the spec
        self.params = make_params(params, overrides)
        self.sim = PaperCSim(self.params, num_envs, seed, observation, backend)
        self.num_envs = self.sim.num_envs
        self.layout = self.sim.layout
        self.observation_mode = observation
        self.fallback_action = self.params.fallback_action
        self.single_observation_space = observation_space(self.params, observation)
        self.single_action_space = spaces.Discrete(self.params.n_actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._next_episode = 0
        self._needs_reset = True

    def _obs_info(self) -> tuple[np.ndarray, dict[str, Any]]:
        obs, mask, action_mask, _, stopping = self.sim.observe()
        s = self.sim.state
        return obs, {"action_mask": action_mask, "car_mask": mask, "stopping": stopping,
                     "bidirectional": s.bidir.copy(), "next_episode_index": s.ep_index.copy()}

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
        obs, info = self._obs_info()
        zero_i = np.zeros(E, dtype=np.int64)
        info.update({
            "outcome": np.zeros(E, dtype=np.int8), "episode_index": self.sim.state.ep_index.copy(),
            "episode_time": np.zeros(E), "episode_return": np.zeros(E), "episode_steps": zero_i,
            "fallback_steps": zero_i.copy(), "episode_values": {"fallback_steps": zero_i.copy()},
            "final_obs": obs.copy(), "final_action_mask": info["action_mask"].copy(),
            "_final_obs": np.zeros(E, dtype=bool), "new_episode": np.ones(E, dtype=bool),
        })
        return obs, info

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        ep_index = self.sim.state.ep_index.copy()
        outcome, reward = self.sim.step(actions)
        s = self.sim.state
        episode_time = s.substep * self.params.dt_physics
        episode_return, episode_steps = s.ep_return.copy(), s.steps.copy()
        fallback = s.fallback_steps.copy()
        done = outcome != 0
        idx = np.nonzero(done)[0]
        if idx.size:
            f_obs, _, f_amask = self.sim.observe(idx)[:3]
            eps = self._next_episode + np.arange(idx.size, dtype=np.int64)
            self._next_episode += idx.size
            self.sim.reset_slots(idx, eps)
        obs, info = self._obs_info()
        final_obs, final_amask = obs.copy(), info["action_mask"].copy()
        if idx.size:
            final_obs[idx], final_amask[idx] = f_obs, f_amask
        truncated = outcome == PaperCOutcome.TIMEOUT
        terminated = done & ~truncated
        info.update({
            "outcome": outcome, "episode_index": ep_index, "episode_time": episode_time,
            "episode_return": episode_return, "episode_steps": episode_steps,
            "fallback_steps": fallback, "episode_values": {"fallback_steps": fallback},
            "final_obs": final_obs, "final_action_mask": final_amask,
            "_final_obs": done, "new_episode": done.copy(),
        })
        return obs, reward.astype(np.float64), terminated, truncated, info
