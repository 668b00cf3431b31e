"""Native batched gymnasium environment of Paper B's intersection (same-step autoreset)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from tram.sim.stg.vector_env import RAW_BOUND, STGVecEnv

from .core import PaperBSim
from .params import PaperBParams

#: extra per-episode values reported in info["episode_values"] for finished episodes
EPISODE_VALUES = ("invalid_actions", "infeasible_plans", "failed_plans")


class PaperBVecEnv(STGVecEnv):
    """E Paper B intersections stepped together: the STG intersection (single or double
    crossing) with ego driven by the MPC planner (`ego_controller = "mpc"`, §4.1) or the
    sliding-mode controller ("sliding_mode", §4.2), Q-masked actions (§5.2) and the reward of
    §5.4. Observation (E, 4 + 5 N) float32, eq. B.9 (N = 4: 24): ego's p, v, a, delta and per
    car slot p_ego_cross, p, v, a, delta, scaled to [-1, 1] ("observed") or raw. Actions and
    info as STGVecEnv's, plus per finished episode `infeasible_plans` and `failed_plans`
    (solves of B.5 that were infeasible / failed: p_crash = 1, the fallback applied), and
    info["p_crash"], info["p_comf"] of the step's decision."""

    params_type = PaperBParams
    sim_type = PaperBSim
    episode_values = EPISODE_VALUES

    def single_spaces(self) -> tuple[spaces.Box, spaces.Discrete]:
        n = 4 + 5 * self.params.n_obs_cars
        bound = 1.0 if self.observation_mode == "observed" else RAW_BOUND
        obs = spaces.Box(-bound, bound, shape=(n,), dtype=np.float32)
        return obs, spaces.Discrete(self.params.n_actions)

    def step(self, actions):
        out = super().step(actions)
        out[4].update({k: v.copy() for k, v in self.sim.terms.items()})
        return out
