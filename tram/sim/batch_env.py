"""The gymnasium layers every simulator shares: a batched simulator wrapped as a native
VectorEnv with same-step autoreset, and a single environment over a VectorEnv of one.

A paper's environment is configuration of these parts (gymnax's separation, shared/STYLE.md):
its parameter class, its array simulator (`BatchSim`), its outcome codes, its spaces, and one
`observe` that turns the simulator's observation into the observation and the info arrays
aligned with it. The episode bookkeeping is written once, here: the episode counter (each
episode is a function of (seed, episode index) only; slot i starts episode i, finished slots
take the next indices in slot order), the autoreset of finished slots within the step, the
final observation of a finished episode, and the per-episode info of the step it ended.

Nothing here assumes a driving simulator: actions are whatever the action space holds (an int
per environment for `Discrete`, a float vector for `Box`), episode time is simulated seconds
where the parameters have a physics step `dt_physics` and decision steps otherwise, and the
outcomes that are truncations are the env's to name (`truncations`).
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import IntEnum
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space


class EpisodeState(Protocol):
    """The (E,) arrays of a simulator state that the wrappers read (both papers' states)."""

    substep: np.ndarray  # int64, physics steps since reset (time = substep * dt_physics); only
    # read where the parameters have a dt_physics
    steps: np.ndarray  # int64, decision steps since reset (the time where there is no dt_physics)
    ep_index: np.ndarray  # int64, episode index
    ep_return: np.ndarray  # float64, undiscounted return so far


class BatchSim(Protocol):
    """A batch of E environments as arrays (tram.sim.paper_d.core.IntersectionSim, PaperCSim)."""

    params: Any  # frozen parameters with to_dict and from_dict (and dt_physics, s, if timed)
    num_envs: int
    seed: int
    layout: Any
    backend: str
    state: EpisodeState

    def __init__(
        self, params: Any, num_envs: int, seed: int, observation: str, backend: str
    ) -> None: ...

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None: ...

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def episode_time(params: Any, state: EpisodeState, idx: Any = slice(None)) -> np.ndarray:
    """Episode time of the rows `idx`: simulated seconds (substep * dt_physics) where `params`
    has a physics step, else decision steps (EnvKind.time_unit "steps"), as float64."""
    dt = getattr(params, "dt_physics", None)
    if dt is None:
        return state.steps[idx].astype(np.float64)
    return state.substep[idx] * dt


def truncation_codes(
    outcomes: type[IntEnum], truncations: tuple[IntEnum, ...] | None
) -> np.ndarray:
    """The int codes of the outcomes that truncate (`truncations`; None: the TIMEOUT member
    where the enum has one, else none)."""
    if truncations is None:
        timeout = getattr(outcomes, "TIMEOUT", None)
        truncations = () if timeout is None else (timeout,)
    return np.array([int(o) for o in truncations], np.int64)


def outcome_label(outcome: IntEnum) -> str:
    """An outcome member's report name: its `label`, or its name in lower case."""
    label = getattr(outcome, "label", None)
    return label if isinstance(label, str) else outcome.name.lower()


def params_from(cls: Any, params: Any, overrides: Mapping[str, Any]) -> Any:
    """`cls` parameters from an instance, a dict of overrides, or None, plus keyword overrides."""
    if params is None:
        base: dict[str, Any] = {}
    elif isinstance(params, cls):
        base = params.to_dict()
    else:
        base = dict(params)
    return cls.from_dict({**base, **overrides})


class BatchVecEnv(gym.vector.VectorEnv):
    """E environments of one simulator stepped together, finished ones reset in the same step.

    A subclass names its parts (`params_type`, `sim_type`, `outcomes`, `episode_values`,
    `final_keys`, `truncations`) and implements `single_spaces` and `observe`. Actions are
    what the action space holds: (E,) ints for `Discrete`, (E, m) floats for `Box`
    (`check_actions` validates them). Returned info (arrays with leading axis E): outcome,
    episode_index, episode_time (s, or decision steps where the params have no dt_physics),
    episode_return, episode_steps and every name of `episode_values` (also gathered in
    info["episode_values"]): of the episode this step belonged to; what `observe` adds, and
    next_episode_index: aligned with the returned observation; final_obs and final_<key> for
    each of `final_keys`: the transition's next observation (the final one where the episode
    ended, else equal to the returned one); _final_obs / new_episode: where it ended. The
    outcomes of `truncations` are truncations (truncated True, terminated False), every other
    non-zero one terminal.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": [],
    }
    params_type: ClassVar[type]
    sim_type: ClassVar[type[BatchSim]]
    outcomes: ClassVar[type[IntEnum]]  # NONE = 0 while running
    #: the outcome members that truncate an episode (a time limit, a horizon) rather than end
    #: it in a terminal state; None: the TIMEOUT member of `outcomes` where there is one
    truncations: ClassVar[tuple[IntEnum, ...] | None] = None
    #: state fields (E,) reported per finished episode, beside the common episode values
    episode_values: ClassVar[tuple[str, ...]] = ()
    #: keys of `observe`'s info that also come as final_<key> with final_obs
    final_keys: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        params: Any = None,
        num_envs: int = 1,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
        **overrides: Any,
    ) -> None:
        overrides.pop("max_episode_steps", None)  # set by gymnasium.make_vec from the spec
        self.params = params_from(self.params_type, params, overrides)
        self.sim = self.sim_type(self.params, num_envs, seed, observation, backend)
        self.num_envs = self.sim.num_envs
        self.layout = self.sim.layout
        self.observation_mode = observation
        self.single_observation_space, self.single_action_space = self.single_spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._next_episode = 0
        self._needs_reset = True
        self._truncation_codes = truncation_codes(self.outcomes, self.truncations)
        # outcome code -> truncated?, a lookup instead of np.isin's sort on every step
        # (int8 codes; a negative one indexes from the end, which is its own slot too)
        self._is_truncation = np.zeros(256, dtype=bool)
        self._is_truncation[self._truncation_codes] = True

    @property
    def backend(self) -> str:
        return self.sim.backend

    # --- the paper's parts ----------------------------------------------------------------
    def single_spaces(self) -> tuple[spaces.Space, spaces.Space]:
        """(observation space, action space) of one environment."""
        raise NotImplementedError

    def observe(self, idx: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(observation, info arrays aligned with it) of every environment or of the rows idx."""
        raise NotImplementedError

    def check_actions(self, actions: Any) -> np.ndarray:
        """The actions as the simulator takes them; raises ValueError on invalid ones."""
        return actions

    # --- bookkeeping ----------------------------------------------------------------------
    def _take_episodes(self, n: int) -> np.ndarray:
        eps = self._next_episode + np.arange(n, dtype=np.int64)
        self._next_episode += n
        return eps

    def _finals(self, obs: np.ndarray, info: dict[str, Any]) -> dict[str, np.ndarray]:
        return {"final_obs": obs.copy(), **{f"final_{k}": info[k].copy() for k in self.final_keys}}

    def _values(self, values: dict[str, np.ndarray]) -> dict[str, Any]:
        return {**values, "episode_values": dict(values)} if values else {}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start new episodes in every slot. A seed restarts the episode counter at 0
        (options={"episode_start": k} starts it at k); without one the counter continues."""
        if seed is not None:
            self.sim.seed = int(seed)
            self._next_episode = 0
        if options and "episode_start" in options:
            self._next_episode = int(options["episode_start"])
        E = self.num_envs
        self.sim.reset_slots(np.arange(E), self._take_episodes(E))
        self._needs_reset = False
        obs, info = self.observe()
        s = self.sim.state
        info.update(
            {
                "outcome": np.zeros(E, dtype=np.int8),
                "episode_index": s.ep_index.copy(),
                "episode_time": np.zeros(E),
                "episode_return": np.zeros(E),
                "episode_steps": np.zeros(E, dtype=np.int64),
                **self._values({k: np.zeros(E, dtype=np.int64) for k in self.episode_values}),
                "next_episode_index": s.ep_index.copy(),
                **self._finals(obs, info),
                "_final_obs": np.zeros(E, dtype=bool),
                "new_episode": np.ones(E, dtype=bool),
            }
        )
        return obs, info

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        actions = self.check_actions(actions)
        ep_index = self.sim.state.ep_index.copy()
        outcome, reward = self.sim.step(actions)
        s = self.sim.state
        episode = {
            "outcome": outcome,
            "episode_index": ep_index,
            "episode_time": episode_time(self.params, s),
            "episode_return": s.ep_return.copy(),
            "episode_steps": s.steps.copy(),
            **self._values({k: getattr(s, k).copy() for k in self.episode_values}),
        }
        done = outcome != 0
        idx = np.nonzero(done)[0]
        if idx.size:
            f_obs, f_info = self.observe(idx)  # before the reset overwrites those slots
            self.sim.reset_slots(idx, self._take_episodes(idx.size))
        obs, info = self.observe()
        finals = self._finals(obs, info)
        if idx.size:
            finals["final_obs"][idx] = f_obs
            for k in self.final_keys:
                finals[f"final_{k}"][idx] = f_info[k]
        truncated = self._is_truncation[outcome.astype(np.int64)]
        terminated = done & ~truncated
        info.update(
            {
                **episode,
                "next_episode_index": self.sim.state.ep_index.copy(),
                **finals,
                "_final_obs": done,
                "new_episode": done.copy(),
            }
        )
        return obs, reward.astype(np.float64), terminated, truncated, info


class BatchOfOneEnv(gym.Env):
    """One environment (no autoreset: call reset after an episode) over a `vector_env` of one.

    reset(seed=s) restarts the episode counter at 0; successive resets run episodes 0, 1, ...
    of that seed (options={"episode_index": k} runs episode k), so episode k here equals
    episode k of the vector env with the same seed. An action is one element of the action
    space: an int for `Discrete`, a float vector for `Box`. info: outcome and outcome_label,
    episode_index, episode_time, episode_return, episode_steps, the vector env's episode
    values and its `observe` info, of this one environment.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    vector_env: ClassVar[type[BatchVecEnv]]

    def __init__(
        self,
        params: Any = None,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
        **overrides: Any,
    ) -> None:
        self.vec = self.vector_env(params, 1, seed, observation, backend, **overrides)
        self.params, self.sim, self.layout = self.vec.params, self.vec.sim, self.vec.layout
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space
        self._next_episode = 0
        self._done = True

    def _info(self, outcome: int, seen: dict[str, np.ndarray]) -> dict[str, Any]:
        s = self.sim.state
        info = {
            "outcome": int(outcome),
            "outcome_label": outcome_label(self.vec.outcomes(outcome)),
            "episode_index": int(s.ep_index[0]),
            "episode_time": float(episode_time(self.params, s, 0)),
            "episode_return": float(s.ep_return[0]),
            "episode_steps": int(s.steps[0]),
            **{k: getattr(s, k)[0].item() for k in self.vec.episode_values},
        }
        for k, a in seen.items():  # row 0; a scalar as its Python value
            info[k] = a[0].item() if a.ndim == 1 else a[0]
        return info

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
        obs, seen = self.vec.observe()
        return obs[0], self._info(0, seen)

    def _batch(self, action: Any) -> np.ndarray:
        """One action as the vector env's batch of one: (1,) int for a discrete space, else
        (1, *shape) in the space's dtype (floats are never rounded)."""
        if isinstance(self.action_space, spaces.Discrete):
            return np.array([int(action)])
        space = self.action_space
        a = np.asarray(action, dtype=space.dtype)
        return a[None] if space.shape is None else a.reshape((1, *space.shape))

    def step(self, action):
        if self._done:
            raise RuntimeError("episode finished: call reset()")
        outcome, reward = self.sim.step(self.vec.check_actions(self._batch(action)))
        out = int(outcome[0])
        self._done = out != 0
        obs, seen = self.vec.observe()
        truncated = out in self.vec._truncation_codes
        terminated = out != 0 and not truncated
        return obs[0], float(reward[0]), bool(terminated), bool(truncated), self._info(out, seen)
