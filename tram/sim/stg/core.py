"""The batched STG simulator without gymnasium wrapping: reset, step and observe a batch."""

from __future__ import annotations

import numpy as np

from . import spawn
from .dynamics import decision_step, visible_cars
from .observation import MODES, layout, observe
from .params import STGParams
from .state import STGState


class STGSim:
    """A batch of E STG intersections as arrays (numpy only: `backend` "auto" and "numpy"
    are the same here)."""

    def __init__(
        self,
        params: STGParams,
        num_envs: int,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
    ) -> None:
        if num_envs < 1:
            raise ValueError("num_envs must be >= 1")
        if observation not in MODES:
            raise ValueError(f"observation must be one of {MODES}, got {observation!r}")
        if backend not in ("auto", "numpy"):
            raise ValueError(f"backend must be 'auto' or 'numpy' (numpy only), got {backend!r}")
        self.params = params
        self.controller = params.controller
        self.num_envs = int(num_envs)
        self.seed = int(seed)
        self.mode = observation
        self.backend = "numpy"
        self.layout = layout(params)
        self.state = STGState.empty(self.num_envs, params.n_obs_cars)

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        spawn.reset_slots(
            self.state,
            np.asarray(env, dtype=np.int64),
            np.asarray(episodes, dtype=np.int64),
            self.seed,
            self.params,
        )

    def check_actions(self, actions) -> np.ndarray:
        """Actions as int64 (E,) in 0..n_actions-1."""
        a = np.asarray(actions).astype(np.int64).reshape(self.num_envs)
        n = self.params.n_actions
        if ((a < 0) | (a >= n)).any():
            raise ValueError(
                f"actions must be in 0..{n - 1} (keep set speed, stop in front of the "
                f"intersection, keep distance to car 1-{self.params.n_obs_cars})"
            )
        return a

    def step(self, actions: np.ndarray):
        """Advance every environment by one decision step. Returns (outcome int8, reward)."""
        a = self.check_actions(actions)
        visible = visible_cars(self.state, self.params)
        self.state, outcome, reward, _ = decision_step(
            self.state, a, visible, self.params, self.controller
        )
        return outcome, reward

    def observe(self, idx: np.ndarray | None = None):
        """(obs, visible, action_mask, intention) of all envs or of the subset idx."""
        s = self.state if idx is None else self.state.take(idx)
        return observe(s, self.params, self.controller, self.mode)
