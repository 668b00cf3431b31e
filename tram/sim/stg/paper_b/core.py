"""The batched simulator of Paper B's intersection (no gymnasium wrapping): the STG
simulator's reset and cars, ego under the MPC or the sliding-mode controller, the reward of
§5.4, and the observation of eq. B.9."""

from __future__ import annotations

import numpy as np

from tram.control.mpc import solve_batched
from tram.sim.layout import ObservationLayout
from tram.sim.stg import spawn
from tram.sim.stg.core import STGSim
from tram.sim.stg.dynamics import visible_cars
from tram.sim.stg.observation import CAR_FEATURES
from tram.sim.stg.observation import observe as observe_a5

from .dynamics import decision_step
from .params import PaperBParams
from .state import PaperBState

EGO_FEATURES = ("p_ego", "v_ego", "a_ego", "delta_ego")


def layout(prm: PaperBParams) -> ObservationLayout:
    """Eq. B.9: ego's p, v, a, delta and per car slot the STG simulator's five features."""
    return ObservationLayout(
        len(EGO_FEATURES), prm.n_obs_cars, len(CAR_FEATURES), EGO_FEATURES, CAR_FEATURES
    )


def observe(s: PaperBState, prm: PaperBParams, ctl, mode: str):
    """Eq. B.9's inputs: eq. A.5 (tram.sim.stg.observation) without its predicted
    accelerations a_{t+1}^{e,A} (B.9 has none; for the MPC ego they would be the sliding-mode
    controller's, which does not drive). (obs, visible, action_mask, intention)."""
    obs, visible, mask, intention = observe_a5(s, prm, ctl, mode)
    keep = np.r_[0:4, 4 + prm.n_actions : obs.shape[1]]
    return np.ascontiguousarray(obs[:, keep]), visible, mask, intention


class PaperBSim(STGSim):
    """A batch of E Paper B intersections as arrays. `solve` is the planner's batched solver
    (tram.control.mpc.solve_batched; a test may pass one that fails)."""

    def __init__(
        self,
        params: PaperBParams,
        num_envs: int,
        seed: int = 0,
        observation: str = "observed",
        backend: str = "auto",
        solve=solve_batched,
    ) -> None:
        super().__init__(params, num_envs, seed, observation, backend)
        self.layout = layout(params)
        self.state = PaperBState.empty_b(self.num_envs, params.n_obs_cars, params.horizon)
        self.solve = solve
        #: the last decision's B.18 terms, (E,) each: p_crash and p_comf
        self.terms: dict[str, np.ndarray] = {}

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        env = np.asarray(env, dtype=np.int64)
        spawn.reset_slots(
            self.state, env, np.asarray(episodes, dtype=np.int64), self.seed, self.params
        )
        s = self.state
        s.plan_p[env], s.plan_v[env], s.plan_a[env], s.plan_k[env] = 0.0, 0.0, 0.0, 0
        s.infeasible_plans[env], s.failed_plans[env], s.t_pred[env] = 0, 0, np.nan

    def step(self, actions: np.ndarray):
        """Advance every environment by one decision. Returns (outcome int8, reward)."""
        a = self.check_actions(actions)
        visible = visible_cars(self.state, self.params)
        self.state, outcome, reward, self.terms = decision_step(
            self.state, a, visible, self.params, self.controller, self.solve
        )
        return outcome, reward

    def observe(self, idx: np.ndarray | None = None):
        s = self.state if idx is None else self.state.take(idx)
        return observe(s, self.params, self.controller, self.mode)
