"""The STG intersection as an env kind (`env = "stg"`): its contract with the runner, store
and reports (Paper A; Paper B reuses it with `crossings = 2`, `d_cross` and
`invalid_action = "mask"`).

Outcomes: success, collision, timeout (a truncation). One observation variant, "observed":
eq. A.5 already scaled by sight range, v_max and a_max by the simulator (Paper A §6.3), so no
scaler. The env reports per finished episode how many decisions chose a car that was not there
(`invalid_actions`).
"""

from __future__ import annotations

from typing import Any

from tram.contract.envs import EnvKind, OutcomeSpec, register_env_kind

from .outcomes import SUCCESS, TERMINAL, STGOutcome
from .params import STGParams
from .vector_env import EPISODE_VALUES

OUTCOMES = OutcomeSpec(
    codes={int(o): o.label for o in STGOutcome if o is not STGOutcome.NONE},
    success=tuple(o.label for o in SUCCESS),
    terminal=tuple(o.label for o in TERMINAL),
)

OBSERVATIONS = {
    "observed": "eq. A.5: ego's and each car's distances, speeds, accelerations and "
    "intersection starts, and ego's predicted acceleration per action, scaled to [-1, 1]",
}


def _params(params: Any) -> STGParams:
    return params if isinstance(params, STGParams) else STGParams.from_dict(params)


def resolve(params: dict[str, Any]) -> dict[str, Any]:
    return _params(params).to_dict()


def make_vec(params: dict[str, Any], num_envs: int, seed: int, observation: str):
    from .vector_env import STGVecEnv

    return STGVecEnv(_params(params), num_envs=num_envs, seed=seed, observation=observation)


def layout(params: dict[str, Any], observation: str):
    from .observation import layout as a5_layout

    return a5_layout(_params(params))


STG = register_env_kind(
    EnvKind(
        name="stg",
        description="Paper A's short-term-goal intersection: single or double crossing, 1-4 "
        "cars that take way, give way or drive cautiously, sliding-mode STG actions",
        resolve=resolve,
        make_vec=make_vec,
        layout=layout,
        outcomes=OUTCOMES,
        observations=OBSERVATIONS,
        observation_form="car_set",
        scaler=None,
        episode_values=EPISODE_VALUES,
        eval_caption="reference: Paper A §7 (success and collision rates) and Paper B Table 1",
    )
)
