"""The batched simulator without any gymnasium wrapping: reset, step and observe a batch.

`IntersectionSim` owns a SimState and applies the pure functions of dynamics.py (or the
numba kernel of kernel_numba.py, same semantics) to it. Both gymnasium environments are thin
layers over it.
"""

from __future__ import annotations

import numpy as np

from tram.sim.backend import resolve_backend

from . import spawn
from .dynamics import decision_step as decision_step_numpy
from .observation import layout_for_mode, observe
from .params import IntersectionParams
from .state import SimState


class IntersectionSim:
    """A batch of E intersection environments (Paper D) as arrays."""

    def __init__(
        self,
        params: IntersectionParams,
        num_envs: int,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
    ) -> None:
        if num_envs < 1:
            raise ValueError("num_envs must be >= 1")
        self.params = params
        self.num_envs = int(num_envs)
        self.seed = int(seed)
        self.mode = observation
        self.layout = layout_for_mode(observation, params.n_obs_cars)
        self.oracle_layout = layout_for_mode("oracle", params.n_obs_cars)
        self.backend = resolve_backend(backend)
        if self.backend == "numba":
            from . import kernel_numba as kn

            self._decision_step = lambda s, a, prm: kn.decision_step_numba(s, a, prm, inplace=True)
            self._reset = kn.reset_slots_numba
            self._observe = lambda s, prm, mode, rows: kn.observe_numba(
                s, prm, mode, self._rows if rows is None else rows
            )
        else:
            self._decision_step = decision_step_numpy
            self._reset = spawn.reset_slots
            self._observe = lambda s, prm, mode, rows: observe(
                s if rows is None else s.take(rows), prm, mode
            )
        self.state = SimState.empty(self.num_envs, params.n_cars)
        self._rows = np.arange(self.num_envs, dtype=np.int64)

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        self._reset(
            self.state,
            np.asarray(env, dtype=np.int64),
            np.asarray(episodes, dtype=np.int64),
            self.seed,
            self.params,
        )

    def step(self, actions: np.ndarray):
        """Advance every environment by one decision step. Returns (outcome int8, reward)."""
        s, outcome, reward, spawned = self._decision_step(self.state, actions, self.params)
        if spawned.any():
            env, slot = np.nonzero(spawned)
            spawn.draw_pending(s, env, slot, self.params)
        self.state = s
        return outcome, reward

    def observe(self, idx: np.ndarray | None = None):
        """(obs, oracle_obs, car_mask, car_id, intention) of all envs or of the subset idx."""
        return self._observe(self.state, self.params, self.mode, idx)
