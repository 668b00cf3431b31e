"""The batched Paper C simulator without gymnasium wrapping: reset, step and observe a batch."""

from __future__ import annotations

import numpy as np

from tram.sim.backend import resolve_backend

from . import spawn
from .dynamics import FOLLOW_FIRST, decision_step
from .observation import MODES, layout, observe, slot_cars
from .params import PaperCParams
from .state import PaperCState


class PaperCSim:
    """A batch of E Paper C intersections as arrays. `backend`: "numba" (the compiled decision
    step of kernel_numba.py, bit-identical), "numpy", or "auto" (numba when it imports)."""

    def __init__(
        self,
        params: PaperCParams,
        num_envs: int,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
    ) -> None:
        if num_envs < 1:
            raise ValueError("num_envs must be >= 1")
        if observation not in MODES:
            raise ValueError(f"observation must be one of {MODES}, got {observation!r}")
        self.params = params
        self.num_envs = int(num_envs)
        self.seed = int(seed)
        self.mode = observation
        self.layout = layout(params)
        self.state = PaperCState.empty(self.num_envs, params.n_obs_cars)
        self.backend = resolve_backend(backend, kernel="tram.sim.paper_c.kernel_numba")
        self._decision_step = decision_step
        if self.backend == "numba":
            from .kernel_numba import decision_step_numba

            self._decision_step = decision_step_numba

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        spawn.reset_slots(
            self.state,
            np.asarray(env, dtype=np.int64),
            np.asarray(episodes, dtype=np.int64),
            self.seed,
            self.params,
        )

    def check_actions(self, actions) -> np.ndarray:
        """Actions as int64 (E,); 0..n_actions-1 are the learner's, n_actions is a_safe."""
        a = np.asarray(actions).astype(np.int64).reshape(self.num_envs)
        hi = self.params.fallback_action
        if ((a < 0) | (a > hi)).any():
            raise ValueError(
                f"actions must be in 0..{hi - 1} (take way, give way, follow car 1-"
                f"{self.params.n_obs_cars}) or {hi} (fallback a_safe)"
            )
        return a

    def step(self, actions: np.ndarray):
        """Advance every environment by one decision step. Returns (outcome int8, reward)."""
        a = self.check_actions(actions)
        s = self.state
        slot = np.clip(a - FOLLOW_FIRST, 0, self.params.n_obs_cars - 1)
        # the car the agent saw in that slot
        car = slot_cars(s, self.params)[np.arange(self.num_envs), slot]
        s, outcome, reward, moved = self._decision_step(s, a, car, self.params)
        if moved.any():
            env, j = np.nonzero(moved)
            spawn.draw_pending(s, env, j, self.params)
        self.state = s
        return outcome, reward

    def observe(self, idx: np.ndarray | None = None):
        """(obs, car_mask, action_mask, slot_car, stopping) of all envs or of the subset idx."""
        s = self.state if idx is None else self.state.take(idx)
        return observe(s, self.params, self.mode)
