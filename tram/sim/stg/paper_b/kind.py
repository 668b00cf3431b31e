"""Paper B's intersection as an env kind (`env = "stg_b"`): its contract with the runner,
store and reports. The outcomes are the STG intersection's (success, collision, timeout);
each finished episode also reports `invalid_actions`, `infeasible_plans` and `failed_plans`
(solves of problem B.5 that were infeasible or whose solver failed; 0 for the sliding-mode
ego). Runs record the planner's packages (cvxpy, Clarabel, numba)."""

from __future__ import annotations

from typing import Any

from tram.contract.envs import EnvKind, register_env_kind
from tram.sim.stg.kind import OUTCOMES

from .params import PaperBParams
from .vector_env import EPISODE_VALUES

OBSERVATIONS = {
    "observed": "eq. B.9: ego's distance, speed, acceleration and intersection start, each "
    "car's distances, speed, acceleration and intersection start, scaled to [-1, 1]",
}


def _params(params: Any) -> PaperBParams:
    return params if isinstance(params, PaperBParams) else PaperBParams.from_dict(params)


def resolve(params: dict[str, Any]) -> dict[str, Any]:
    return _params(params).to_dict()


def make_vec(params: dict[str, Any], num_envs: int, seed: int, observation: str):
    from .vector_env import PaperBVecEnv

    return PaperBVecEnv(_params(params), num_envs=num_envs, seed=seed, observation=observation)


def layout(params: dict[str, Any], observation: str):
    from .core import layout as b9_layout

    return b9_layout(_params(params))


STG_B = register_env_kind(
    EnvKind(
        name="stg_b",
        description="Paper B's intersection: the STG intersection with ego under the MPC "
        "planner (§4.1) or the sliding-mode controller (§4.2), Q-masking, the reward B.18",
        resolve=resolve,
        make_vec=make_vec,
        layout=layout,
        outcomes=OUTCOMES,
        observations=OBSERVATIONS,
        observation_form="car_set",
        scaler=None,
        episode_values=EPISODE_VALUES,
        eval_caption="reference: Paper B Table 1 (success rates and collision-to-timeout ratios)",
        packages=("cvxpy", "clarabel", "numba"),
    )
)
