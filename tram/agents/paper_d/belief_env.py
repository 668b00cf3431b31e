"""A belief vector environment: IntersectionVecEnv whose observations are the filter's outputs.

Used to train QID and QPF with the particle filter in the loop (Algorithm 5 lines 12-13) through
`tram.agents.dqn.train.train(..., env_factory=...)`. Each step: the simulator steps, the filter
updates on the noisy observation (D.12), the observation becomes

    mode "qid":  [s_ego, {p_hat, v_hat, P_tw, P_yd}_n]       (D.19; `qid_layout`)
    mode "qpf":  [s_ego, particles, weights]                 (Fig. 3; `ParticleLayout`)

info is the simulator's, with "final_obs" replaced by the final *belief* of a finished episode
and "intention_p_yield" (E, N) added. The simulator's info gives car ids only for the returned
observation, not for the final one of an episode that ended in this step; the final belief then
associates the final cars with the tracks by nearest predicted position (or by
info["final_car_id"] when the simulator provides it). Only truncated transitions bootstrap
from it (a terminal one's Q(b') is multiplied by 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from tram.agents.paper_d.qpf_network import ParticleScaler, build_particle_network
from tram.belief.observations import (
    ParticleLayout,
    estimate_observation,
    qid_layout,
    qpf_observation,
)
from tram.belief.params import FilterParams
from tram.belief.particle_filter import ParticleFilter, episode_of
from tram.sim.layout import split_observation
from tram.sim.paper_d.vector_env import OBS_BOUND, IntersectionVecEnv

MODES = ("qid", "qpf")
_FRESH_ID = 1 << 62  # ids for cars the final-belief association could not match


def reconstruct_ids(
    pf: ParticleFilter, cars: np.ndarray, mask: np.ndarray, dt: float, gate: float
) -> np.ndarray:
    """Car ids for observations without them: each present slot takes the id of the nearest
    unused track by predicted mean position (p - v dt) within `gate` metres, else a fresh id."""
    s = pf.state
    w = np.exp(s.logw)
    mp = np.einsum("em,emn->en", w, s.p) - dt * np.einsum("em,emn->en", w, s.v)
    ids = np.full(mask.shape, -1, np.int64)
    fresh = _FRESH_ID
    for e in range(mask.shape[0]):  # only the few environments that finished this step
        used = ~s.present[e].copy()
        for n in np.nonzero(mask[e])[0]:
            d = np.where(used, np.inf, np.abs(mp[e] - cars[e, n, 0]))
            k = int(np.argmin(d))
            if d[k] <= gate:
                ids[e, n] = s.ids[e, k]
                used[k] = True
            else:
                ids[e, n] = fresh
                fresh += 1
    return ids


class BeliefVecEnv(gym.vector.VectorEnv):
    """E intersection environments observed through the Paper D particle filter."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        params: Any = None,
        num_envs: int = 1,
        seed: int = 0,
        mode: str = "qid",
        filter_params: FilterParams | Mapping[str, Any] | None = None,
        **env_kw: Any,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.env = IntersectionVecEnv(params, num_envs, seed, observation="observed", **env_kw)
        self.params = self.env.params
        if filter_params is None or isinstance(filter_params, Mapping):
            filter_params = FilterParams.from_env(self.params, **dict(filter_params or {}))
        self.filter_params = filter_params
        self.mode = mode
        self.num_envs = self.env.num_envs
        self.obs_layout = self.env.layout
        N = self.obs_layout.n_cars
        # the filter's noise is keyed like the simulator's episodes: (env seed, episode index)
        # with the filter's own tags (tram/sim/rng.py), so an episode's belief is a function of
        # (seed, episode index) whatever the number of environments
        self.filter = ParticleFilter(filter_params, self.num_envs, N, seed=seed)
        if mode == "qid":
            self.layout = qid_layout(N)
        else:
            self.layout = ParticleLayout(self.obs_layout.ego_dim, N, 4, filter_params.n_particles)
        self.single_observation_space = spaces.Box(
            -OBS_BOUND, OBS_BOUND, shape=(self.layout.dim,), dtype=np.float32
        )
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    # --- hooks read by tram.agents.dqn.train (QPF has its own network and scaler) -------------
    def make_network(self, config, n_actions: int):
        if self.mode != "qpf":
            return None
        L = self.layout
        return build_particle_network(
            config, L.ego_dim, L.car_features, L.n_cars, n_actions, L.n_particles
        )

    def make_scaler(self, env_params, normalize: bool):
        if self.mode != "qpf":
            return None
        from tram.sim.paper_d.kind import scaler
        from tram.sim.scaling import InputScaler

        pl = self.layout.particle_layout
        if normalize:
            inner = scaler(self.params, pl)  # the Paper D env kind's scaler on each particle
        else:
            inner = InputScaler.identity(pl.ego_dim, pl.car_features, pl.n_cars)
        return ParticleScaler(inner, self.layout.n_particles)

    # ------------------------------------------------------------------------------------
    def _belief_obs(self, obs: np.ndarray, pf: ParticleFilter) -> np.ndarray:
        ego, cars = split_observation(np.asarray(obs), self.obs_layout)
        if self.mode == "qid":
            return estimate_observation(ego, cars, pf.marginal())
        return qpf_observation(ego, pf.state)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self.filter.seed = int(seed)
        self.filter.reset(episode=episode_of(info))
        self.filter.update_from(obs, info, self.obs_layout)
        b = self._belief_obs(obs, self.filter)
        info = dict(info, final_obs=b.copy(), intention_p_yield=self.filter.marginal())
        return b, info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = np.asarray(terminated) | np.asarray(truncated)
        idx = np.nonzero(done)[0]
        final_b = None
        if idx.size:
            final_b = self._final_belief(idx, info)
        self.filter.reset(done, episode=episode_of(info))
        self.filter.update_from(obs, info, self.obs_layout)
        b = self._belief_obs(obs, self.filter)
        final = b.copy()
        if final_b is not None:
            final[idx] = final_b
        info = dict(info, final_obs=final, intention_p_yield=self.filter.marginal())
        return b, reward, terminated, truncated, info

    def _final_belief(self, idx: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Belief observation of the final observation of the episodes that ended (rows idx)."""
        f_obs = np.asarray(info["final_obs"])[idx]
        ego, cars = split_observation(f_obs, self.obs_layout)
        sub = self.filter.take(idx)
        if "final_car_id" in info and "final_car_mask" in info:
            ids = np.asarray(info["final_car_id"])[idx]
            mask = np.asarray(info["final_car_mask"])[idx]
        else:
            mask = ~((cars[..., 0] == -1.0) & (cars[..., 1] == -1.0))
            fp = self.filter_params
            ids = reconstruct_ids(sub, cars, mask, fp.dt_decision, gate=3.0 * fp.sigma_p + 10.0)
        sub.update(cars[..., :2], ids, mask, ego)
        return self._belief_obs(f_obs, sub)

    def close(self, **kwargs):
        self.env.close()
