"""The Paper C intersection as an env kind (`env = "paperC"`): its contract with the runner,
store and reports.

Outcomes: goal (the success), collision, timeout (a truncation, Sect. 3.5). One observation
variant, "observed": eq. C.7 already normalised to [-1, 1] by the simulator (Sect. 3.4), so
no scaler. The
env reports per finished episode how many decisions applied the fallback action a_safe
(`fallback_steps`, Fig. 7's "criterion violated at least once" is fallback_steps > 0).
`ood_speed` fixes every surrounding car's desired and initial speed (Sect. 4.2, Fig. 7).
"""

from __future__ import annotations

from typing import Any

from tram.contract.envs import EnvKind, EvalOverride, OutcomeSpec, register_env_kind

from .outcomes import SUCCESS, TERMINAL, PaperCOutcome
from .params import OOD_SPEED_RANGE, PaperCParams
from .vector_env import EPISODE_VALUES

OUTCOMES = OutcomeSpec(
    codes={int(o): o.label for o in PaperCOutcome if o is not PaperCOutcome.NONE},
    success=tuple(o.label for o in SUCCESS),
    terminal=tuple(o.label for o in TERMINAL),
)

OBSERVATIONS = {
    # the state is the last observation (Sect. 3.2, k-Markov with k = 1)
    "observed": "ego and per-car distances, speeds, accelerations of eq. C.7 scaled to [-1, 1]",
}


def _params(params: Any) -> PaperCParams:
    return params if isinstance(params, PaperCParams) else PaperCParams.from_dict(params)


def resolve(params: dict[str, Any]) -> dict[str, Any]:
    return _params(params).to_dict()


def make_vec(params: dict[str, Any], num_envs: int, seed: int, observation: str):
    from .vector_env import PaperCVecEnv

    return PaperCVecEnv(_params(params), num_envs=num_envs, seed=seed, observation=observation)


def layout(params: dict[str, Any], observation: str):
    from .observation import layout as c7_layout

    return c7_layout(_params(params))


def _ood_speed(params: dict[str, Any], speed: float) -> dict[str, Any]:
    return {**params, "ood_speed": speed}


PAPER_C = register_env_kind(
    EnvKind(
        name="paperC",
        description="Paper C intersection: single or bidirectional crossing, IDM cars of which a "
        "quarter stop, jerk-limited ego actions at 4 Hz",
        resolve=resolve,
        make_vec=make_vec,
        layout=layout,
        outcomes=OUTCOMES,
        observations=OBSERVATIONS,
        observation_form="car_set",
        scaler=None,
        episode_values=EPISODE_VALUES,
        eval_caption="reference: Paper C Fig. 7 (collisions and a_safe use against the surrounding vehicles' set speed); the thesis gives it as a plot, without values",  # noqa: E501
        eval_overrides={
            "ood_speed": EvalOverride(
                "every surrounding car's desired (and initial) speed",
                *OOD_SPEED_RANGE,
                apply=_ood_speed,
                unit="m/s",
            )
        },
    )
)
