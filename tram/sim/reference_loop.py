"""The per-environment loop that drives a paper's scalar reference environments like its
vectorised VectorEnv: the same episode counter and same-step autoreset, one Python object per
environment (the baseline of the env benchmarks and the oracle of the equivalence tests).

It shares no code with tram.sim.batch_env on purpose: the equivalence tests check the
vectorised bookkeeping against this independent one.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, ClassVar

import numpy as np

from . import rng


class ScalarEnv:
    """What every reference environment shares: its parameters, seed and car slots (a list
    of `car_type`, `getattr(prm, slots)` long), and the episode's counter-RNG draws.

    A subclass implements reset(episode) (sets `ep`, `key`, `substep` or `steps`),
    step(action) -> (outcome, reward) and observe(mode) -> (observation, extras ...). Episode
    time is substep * dt_physics where the parameters have a physics step, else `steps`."""

    car_type: ClassVar[type]
    slots: ClassVar[str] = "n_cars"  # the parameter that gives the number of car slots
    ep: int  # index of the running episode
    key: int  # counter-RNG key of (seed, ep)
    substep: int  # physics steps since reset (read where the parameters have dt_physics)
    steps: int  # decision steps since reset (the episode time where they have none)

    def __init__(self, prm: Any, seed: int) -> None:
        self.prm, self.seed = prm, seed
        self.cars = [self.car_type() for _ in range(getattr(prm, self.slots))]

    def _u(self, tag: int, a: int, b: int) -> float:
        return rng.uniform_scalar(self.key, tag, a, b)

    def reset(self, episode: int) -> None:
        raise NotImplementedError

    def step(self, action: Any) -> tuple[int, float]:
        raise NotImplementedError

    def observe(self, mode: str) -> tuple[list, ...]:
        raise NotImplementedError


class ReferenceLoop:
    """A list of `env_type` environments with the episode counter and same-step autoreset of
    the vectorised VectorEnv (slot i starts episode i; finished slots take the next indices in
    slot order).

    A subclass names its parts: `env_type(params, seed)`, `outcomes`, `truncations` (the
    outcome members that truncate; None: the TIMEOUT member where `outcomes` has one),
    `observed`: the info names and dtypes of observe()'s extras after the observation, and
    `episode_fields`: (info name, env attribute, dtype) read after each step.
    """

    env_type: ClassVar[type[ScalarEnv]]
    outcomes: ClassVar[type[IntEnum]]
    truncations: ClassVar[tuple[IntEnum, ...] | None] = None
    observed: ClassVar[tuple[tuple[str, Any], ...]] = ()
    episode_fields: ClassVar[tuple[tuple[str, str, Any], ...]] = ()

    def __init__(
        self, params: Any, num_envs: int, seed: int, observation: str = "observed"
    ) -> None:
        self.prm, self.num_envs, self.seed, self.mode = params, num_envs, seed, observation
        self.envs: list[ScalarEnv] = [self.env_type(params, seed) for _ in range(num_envs)]

    def _truncation_codes(self) -> list[int]:
        if self.truncations is not None:
            return [int(o) for o in self.truncations]
        timeout = getattr(self.outcomes, "TIMEOUT", None)
        return [] if timeout is None else [int(timeout)]

    def _pack(self, seen: list[tuple[list, ...]]) -> tuple[np.ndarray, dict[str, Any]]:
        info = {
            name: np.array([o[k + 1] for o in seen], dtype=dtype)
            for k, (name, dtype) in enumerate(self.observed)
        }
        return np.array([o[0] for o in seen], dtype=np.float32), info

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start episodes 0..E-1 (of `seed` if given)."""
        if seed is not None:
            self.seed = int(seed)
        for i, e in enumerate(self.envs):
            e.seed = self.seed
            e.reset(i)
        self.next_episode = self.num_envs
        return self._pack([e.observe(self.mode) for e in self.envs])

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """(obs, reward, terminated, truncated, info) like the VectorEnv (fewer info keys)."""
        E = self.num_envs
        outcome = np.zeros(E, dtype=np.int8)
        reward, ep_time = np.zeros(E), np.zeros(E)
        ep_index = np.zeros(E, dtype=np.int64)
        values = {name: np.zeros(E, dtype=dtype) for name, _, dtype in self.episode_fields}
        final_obs: list[Any] = [None] * E
        seen = []
        actions = np.asarray(actions)
        discrete = actions.ndim == 1  # an int per env; (E, m): a vector per env (Box)
        dt = getattr(self.prm, "dt_physics", None)
        for i, e in enumerate(self.envs):
            out, r = e.step(int(actions[i]) if discrete else actions[i])
            outcome[i], reward[i], ep_index[i] = out, r, e.ep
            ep_time[i] = e.steps if dt is None else e.substep * dt
            for name, attr, _ in self.episode_fields:
                values[name][i] = getattr(e, attr)
            if out != 0:
                final_obs[i] = e.observe(self.mode)[0]
                e.reset(self.next_episode)
                self.next_episode += 1
            seen.append(e.observe(self.mode))
        obs, info = self._pack(seen)
        info.update(
            {
                "outcome": outcome,
                "episode_index": ep_index,
                "episode_time": ep_time,
                **values,
                "final_obs": final_obs,
            }
        )
        trunc = np.isin(outcome, self._truncation_codes())
        return obs, reward, (outcome != 0) & ~trunc, trunc, info
