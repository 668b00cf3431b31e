"""Paper E's task families as env kinds: `chain`, `cartpole` and `lqr` (Paper E §8).

A scenario's `params` name one task of a family (Chain's slip, CartPole's physical constants,
the LQR's stiffness vector or the task seed that draws it); `resolve` writes out every default,
so the run key names the task. A target scenario's params add `target = {setting, sources}`
(targets.py): the run's seed then names one novel task inside or outside the sources' hull,
drawn when the env is made (`task_params`). Every kind has one observation variant, "state"
(flat), and counts episode time in decisions.
"""

from __future__ import annotations

from typing import Any

from tram.contract.envs import EnvKind, OutcomeSpec, register_env_kind

from .cartpole import CartPoleOutcome, CartPoleParams, CartPoleVecEnv
from .cartpole import layout as cartpole_layout
from .chain import ChainOutcome, ChainParams, ChainVecEnv
from .chain import layout as chain_layout
from .lqr import LqrOutcome, LqrParams, LqrVecEnv
from .lqr import layout as lqr_layout
from .targets import draw_target, resolve_target


def task_params(kind: str, params: dict[str, Any], seed: int) -> dict[str, Any]:
    """The task a scenario's params name for a run of `seed` (a target scenario's draw)."""
    return draw_target(kind, params, seed)[0] if "target" in params else params


def _codes(outcomes) -> dict[int, str]:
    return {int(o): o.label for o in outcomes if int(o) != 0}


def _kind(name, description, params_type, vec_type, layout, outcomes, terminal, actions, obs):
    def resolve(params: dict[str, Any]) -> dict[str, Any]:
        if "target" in params:
            return resolve_target(name, params)
        return params_type.from_dict(params).to_dict()

    def make_vec(params: dict[str, Any], num_envs: int, seed: int, observation: str):
        task = params_type.from_dict(task_params(name, params, seed))
        return vec_type(task, num_envs=num_envs, seed=seed, observation=observation)

    def task_layout(params: dict[str, Any], observation: str):
        base = {k: v for k, v in params.items() if k != "target"}
        return layout(params_type.from_dict(base))

    return register_env_kind(
        EnvKind(
            name=name,
            description=description,
            resolve=resolve,
            make_vec=make_vec,
            layout=task_layout,
            outcomes=OutcomeSpec(codes=_codes(outcomes), success=(), terminal=terminal),
            observations={"state": obs},
            observation_form="flat",
            time_unit="steps",
            actions=actions,
        )
    )


CHAIN = _kind(
    "chain",
    "Paper E: Chain (Dearden et al.), 5 states and 2 actions, slip probability p in [0, 0.5]",
    ChainParams,
    ChainVecEnv,
    chain_layout,
    ChainOutcome,
    (),
    "discrete",
    "the state, one-hot",
)
CARTPOLE = _kind(
    "cartpole",
    "Paper E: CartPole (Barto et al.), gymnasium's Euler dynamics with the physical "
    "constants as params",
    CartPoleParams,
    CartPoleVecEnv,
    cartpole_layout,
    CartPoleOutcome,
    ("fallen",),
    "discrete",
    "(x, x_dot, theta, theta_dot)",
)
LQR = _kind(
    "lqr",
    "Paper E: dm_control's lqr (springs in a chain, stiffness U(15, 25) per task), "
    "continuous controls",
    LqrParams,
    LqrVecEnv,
    lqr_layout,
    LqrOutcome,
    ("converged",),
    "box",
    "(joint positions, joint velocities)",
)
