"""Single-environment gymnasium wrapper of the Paper C intersection: the batch of one."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .core import PaperCSim
from .outcomes import PaperCOutcome
from .params import PaperCParams, make_params
from .vector_env import observation_space


class PaperCEnv(gym.Env):
    """One Paper C intersection (no autoreset: call reset after an episode).

    Actions: the learner's Discrete(6) (take way, give way, follow car 1-4), and
    `fallback_action` = 6 for a_safe, accepted by step although outside action_space.
    reset(seed=s) restarts the episode counter at 0; successive resets run episodes 0, 1, ...
    of that seed (options={"episode_index": k} runs episode k), so episode k here equals
    episode k of a PaperCVecEnv with the same seed.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, params: PaperCParams | Mapping[str, Any] | None = None, seed: int = 0,
                 observation: str = "observed", backend: str = "auto", **overrides: Any) -> None:
        self.params = make_params(params, overrides)
        self.sim = PaperCSim(self.params, 1, seed, observation, backend)
        self.layout = self.sim.layout
        self.fallback_action = self.params.fallback_action
        self.observation_space = observation_space(self.params, observation)
        self.action_space = spaces.Discrete(self.params.n_actions)
        self._next_episode = 0
        self._done = True

    def _info(self, outcome: int, mask, action_mask, stopping) -> dict[str, Any]:
        s = self.sim.state
        return {
            "outcome": int(outcome), "outcome_label": PaperCOutcome(outcome).label,
            "episode_index": int(s.ep_index[0]),
            "episode_time": float(s.substep[0] * self.params.dt_physics),
            "episode_return": float(s.ep_return[0]), "episode_steps": int(s.steps[0]),
            "fallback_steps": int(s.fallback_steps[0]), "bidirectional": bool(s.bidir[0]),
            "action_mask": action_mask[0], "car_mask": mask[0], "stopping": stopping[0],
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.sim.seed = int(seed)
            self._next_episode = 0
        if options and "episode_index" in options:
            self._next_episode = int(options["episode_index"])
        self.sim.reset_slots(np.array([0]), np.array([self._next_episode]))
        self._next_episode += 1
        self._done = False
        obs, mask, action_mask, _, stopping = self.sim.observe()
        return obs[0], self._info(0, mask, action_mask, stopping)

    def step(self, action):
        if self._done:
            raise RuntimeError("episode finished: call reset()")
        outcome, reward = self.sim.step(np.array([int(action)]))
        out = int(outcome[0])
        self._done = out != 0
        obs, mask, action_mask, _, stopping = self.sim.observe()
        truncated = out == PaperCOutcome.TIMEOUT
        terminated = out != 0 and not truncated
        info = self._info(out, mask, action_mask, stopping)
        return obs[0], float(reward[0]), bool(terminated), bool(truncated), info
