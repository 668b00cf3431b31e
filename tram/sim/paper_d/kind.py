"""The Paper D intersection as an env kind: its contract with the runner, store and reports.

Outcomes come from `tram.sim.paper_d.outcomes` (success = goal or safe stop, Paper D §5);
observations are the noisy one (D.12) and the oracle's true state with intentions (D.11); the
scaler brings every feature to about [-1, 1] from the scenario's ranges (Papers B, C);
`ood_speed` fixes every surrounding car's desired speed for out-of-distribution evaluation (as
Paper C §4 does).
"""

from __future__ import annotations

from typing import Any

from tram.contract.envs import EnvKind, EvalOverride, OutcomeSpec, register_env_kind
from tram.sim.paper_d.outcomes import SUCCESS, TABLE_ORDER, TERMINAL, Outcome

OUTCOMES = OutcomeSpec(
    codes={int(o): o.label for o in Outcome if o is not Outcome.NONE},
    success=tuple(o.label for o in SUCCESS),
    terminal=tuple(o.label for o in TERMINAL),
    order=tuple(o.label for o in TABLE_ORDER),
    colors={
        Outcome.GOAL.label: "tab:green",
        Outcome.SAFE_STOP.label: "tab:blue",
        Outcome.COLLISION.label: "tab:red",
        Outcome.DEADLOCK.label: "tab:orange",
        Outcome.TIMEOUT.label: "tab:gray",
    },
)

OBSERVATIONS = {
    "observed": "noisy positions and speeds of the observed cars (eq. D.12)",
    "oracle": "true positions, speeds and one-hot intentions (eq. D.11)",
    "true": "true positions and speeds without intentions (D.11 less zeta; ch. 4.2)",
}

#: Accepted `ood_speed` range, m/s (choice: from below the training range 2-7 m/s up to the
#: 20 m/s of Paper C's out-of-distribution figure; docs/assumptions.md).
OOD_SPEED_RANGE = (1.0, 20.0)


def _params(params: Any):
    from tram.sim.paper_d.params import IntersectionParams

    return (
        params if isinstance(params, IntersectionParams) else IntersectionParams.from_dict(params)
    )


def resolve(params: dict[str, Any]) -> dict[str, Any]:
    """Every parameter, less those added by issue 9 while they hold their old value
    (IntersectionParams.compact_dict): a `paperD-easy` config keeps its pre-issue-9 run keys."""
    return _params(params).compact_dict()


def make_vec(params: dict[str, Any], num_envs: int, seed: int, observation: str):
    from tram.sim.paper_d.vector_env import IntersectionVecEnv

    return IntersectionVecEnv(
        _params(params), num_envs=num_envs, seed=seed, observation=observation
    )


def layout(params: dict[str, Any], observation: str):
    from tram.sim.paper_d.observation import layout_for_mode

    return layout_for_mode(observation, _params(params).n_obs_cars)


def scaler(params: Any, layout):
    """Scales that bring every feature to about [-1, 1] (Papers B, C), from the scenario's
    ranges; `params` is a params dict or IntersectionParams (None: the thesis defaults)."""
    from tram.sim.scaling import InputScaler

    p = _params(params or {})
    v_cars = max(p.v_desired_max, p.v0_max)
    ranges = {
        "p_goal": p.ego_start_max + p.lane_width + p.goal_distance,
        "p_int": p.ego_start_max,
        "v_ego": max(p.ego_v_desired, p.ego_v0),
        "t_stop": p.T_stop,
        "p_hat": p.p_lim,
        "p": p.p_lim,
        "v_hat": v_cars,
        "v": v_cars,
    }
    ego = tuple(ranges.get(n, 1.0) for n in layout.ego_names)
    cars = tuple(ranges.get(n, 1.0) for n in layout.car_names)  # intentions are one-hot already
    return InputScaler(ego, cars, layout.n_cars)


def _ood_speed(params: dict[str, Any], speed: float) -> dict[str, Any]:
    return {**params, "v_desired_min": speed, "v_desired_max": speed}


PAPER_D = register_env_kind(
    EnvKind(
        name="paperD",
        description="Paper D intersection: IDM cars with hidden take-way/yield intentions",
        resolve=resolve,
        make_vec=make_vec,
        layout=layout,
        outcomes=OUTCOMES,
        observations=OBSERVATIONS,
        observation_form="car_set",
        scaler=scaler,
        eval_caption="no thesis counterpart: Paper D evaluates in distribution only; ood_speed tests other cars' desired speeds as Paper C Sect. 4.2 does (docs/assumptions.md)",  # noqa: E501
        eval_overrides={
            "ood_speed": EvalOverride(
                "every surrounding car's desired speed (v_desired_min = v_desired_max)",
                *OOD_SPEED_RANGE,
                apply=_ood_speed,
                unit="m/s",
            )
        },
    )
)
