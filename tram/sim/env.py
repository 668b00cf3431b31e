"""Single-environment gymnasium wrapper: the batched simulator with a batch of one."""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .core import IntersectionSim
from .outcomes import Outcome
from .params import IntersectionParams
from .vector_env import make_params, observation_space


class IntersectionEnv(gym.Env):
    """One Paper D intersection environment (no autoreset: call reset after an episode).

    reset(seed=s) restarts the episode counter at 0; successive resets run episodes 0, 1, ...
    of that seed (options={"episode_index": k} runs episode k), so episode k here equals
    episode k of an IntersectionVecEnv with the same seed.
    """

    metadata = {"render_modes": []}

    def __init__(self, params: IntersectionParams | Mapping[str, Any] | None = None, seed: int = 0,
                 observation: str = "observed", backend: str = "auto", **overrides: Any) -> None:
        self.params = make_params(params, overrides)
        self.sim = IntersectionSim(self.params, 1, seed, observation, backend)
        self.layout = self.sim.layout
        self.observation_space = observation_space(self.layout)
        self.action_space = spaces.Discrete(2)
        self._next_episode = 0
        self._done = True

    def _info(self, outcome: int, oracle, mask, ids, intention) -> dict[str, Any]:
        s = self.sim.state
        return {
            "outcome": int(outcome), "outcome_label": Outcome(outcome).label,
            "episode_index": int(s.ep_index[0]), "episode_time": float(s.substep[0] * self.params.dt_physics),
            "episode_return": float(s.ep_return[0]), "episode_steps": int(s.steps[0]),
            "oracle_obs": oracle[0], "car_mask": mask[0], "car_id": ids[0], "intention": intention[0],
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
        obs, oracle, mask, ids, intention = self.sim.observe()
        return obs[0], self._info(0, oracle, mask, ids, intention)

    def step(self, action):
        if self._done:
            raise RuntimeError("episode finished: call reset()")
        outcome, reward = self.sim.step(np.array([int(action)]))
        out = int(outcome[0])
        self._done = out != 0
        obs, oracle, mask, ids, intention = self.sim.observe()
        terminated = out != 0 and out != Outcome.TIMEOUT
        truncated = out == Outcome.TIMEOUT
        return obs[0], float(reward[0]), bool(terminated), bool(truncated), self._info(out, oracle, mask, ids, intention)
