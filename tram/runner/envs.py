"""Environment kinds a scenario may name, and how to build them from resolved params.

A scenario in experiments.toml is configuration of shared parts: `env` picks the simulator
family and `params` overrides its thesis defaults. Resolution fills in every default, so the
run key changes whenever any effective parameter does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class EnvKind:
    name: str
    description: str
    resolve: Callable[[dict[str, Any]], dict[str, Any]]  # params -> full params (raises ValueError)
    make_vec: Callable[[dict[str, Any], int, int, str], Any]  # (params, num_envs, seed, obs)
    layout: Callable[[dict[str, Any], str], Any]  # (params, observation) -> ObservationLayout


def _paper_d_resolve(params: dict[str, Any]) -> dict[str, Any]:
    from tram.sim.params import IntersectionParams

    return IntersectionParams.from_dict(params).to_dict()


def _paper_d_make_vec(params: dict[str, Any], num_envs: int, seed: int, observation: str):
    from tram.sim.params import IntersectionParams
    from tram.sim.vector_env import IntersectionVecEnv

    return IntersectionVecEnv(IntersectionParams.from_dict(params), num_envs=num_envs,
                              seed=seed, observation=observation)


def _paper_d_layout(params: dict[str, Any], observation: str):
    from tram.sim.params import IntersectionParams
    from tram.sim.vector_env import IntersectionVecEnv

    env = IntersectionVecEnv(IntersectionParams.from_dict(params), num_envs=1, seed=0,
                             observation=observation)
    try:
        return env.layout
    finally:
        env.close()


ENV_KINDS: dict[str, EnvKind] = {
    "paperD": EnvKind(
        name="paperD",
        description="Paper D intersection: IDM cars with hidden take-way/yield intentions",
        resolve=_paper_d_resolve,
        make_vec=_paper_d_make_vec,
        layout=_paper_d_layout,
    ),
}


def env_kinds() -> dict[str, EnvKind]:
    return ENV_KINDS


def validate_scenario_params(env: str, params: dict[str, Any]) -> dict[str, Any]:
    return ENV_KINDS[env].resolve(params)
