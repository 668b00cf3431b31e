"""The `dqn` agent kind (double DQN, Paper D Alg. 5 with the Fig. 2 network; Paper C's
learner settings by its `train` table): resolve, build, train one seed or a seed group.

It acts in every env kind with discrete actions: the Fig. 2 network on a car-set observation
(Papers C, D), a plain MLP on a flat one (tram.agents.dqn.network.FlatNet)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from tram.contract.agents import AgentKind, TrainOutput, register_agent_kind


def dqn_step_cost(env_s: float, grad_s: float) -> Callable[[dict], float]:
    """Seconds per env step of a DQN-family training: acting and simulating, plus one gradient
    step's cost per grad_steps_per_env_step (measured on the quick profile, 2 shared cores;
    docs/results/throughput.md)."""
    return lambda train: env_s + grad_s * float(train.get("grad_steps_per_env_step", 1.0))


def _dqn_resolve(params: dict, train: dict) -> tuple[dict, dict]:
    from tram.agents.dqn.config import DQNConfig

    params = dict(params)
    # Which variants exist is the env kind's to say: checked per scenario when the file loads.
    observation = params.pop("observation", "observed")
    if not isinstance(observation, str):
        raise TypeError(
            f"param 'observation' must be a string (an observation variant of the "
            f"scenario's env kind), got {observation!r}"
        )
    merged = DQNConfig.from_dict({**params, **train}).to_dict()
    return {"observation": observation, **{k: merged[k] for k in merged if k in params}}, merged


def _dqn_build(
    params: dict,
    layout,
    checkpoint=None,
    thresholds=None,
    *,
    env=None,
    env_params=None,
    episode_seed=None,
):
    from tram.agents.dqn.agent import DQNAgent

    if checkpoint is None:
        raise ValueError("a dqn agent needs a trained checkpoint")
    return DQNAgent.load(checkpoint)


def snapshot(path: Path | None, every: int):
    from tram.agents.dqn.snapshot import Snapshot

    return Snapshot(Path(path), int(every)) if path is not None and every > 0 else None


def _dqn_train(
    params: dict,
    train: dict,
    *,
    env,
    env_params: dict,
    seed: int,
    total_env_steps: int,
    checkpoint_path: Path,
    on_progress=None,
    snapshot_path: Path | None = None,
    snapshot_every: int = 0,
) -> TrainOutput:
    from tram.agents.dqn.config import DQNConfig
    from tram.agents.dqn.train import train as train_dqn

    result = train_dqn(
        DQNConfig.from_dict(train),
        env,
        env_params,
        seed=seed,
        observation=params["observation"],
        total_env_steps=total_env_steps,
        checkpoint_path=checkpoint_path,
        on_progress=on_progress,
        snapshot=snapshot(snapshot_path, snapshot_every),
    )
    return train_output(result)


def _dqn_train_group(
    params: dict,
    train: dict,
    *,
    env,
    env_params: dict,
    seeds: list[int],
    total_env_steps: int,
    checkpoint_paths: list[Path],
    on_progress=None,
    snapshot_path: Path | None = None,
    snapshot_every: int = 0,
) -> list[TrainOutput]:
    """Seeds of one agent in one execution over a member axis (tram.agents.grouped)."""
    from tram.agents.dqn.config import DQNConfig
    from tram.agents.dqn.train import train_group

    results = train_group(
        DQNConfig.from_dict(train),
        env,
        env_params,
        seeds=seeds,
        observation=params["observation"],
        total_env_steps=total_env_steps,
        checkpoint_paths=checkpoint_paths,
        on_progress=on_progress,
        snapshot=snapshot(snapshot_path, snapshot_every),
    )
    return [train_output(r) for r in results]


def train_output(result) -> TrainOutput:
    return TrainOutput(
        checkpoint=Path(result.checkpoint_path),
        metrics=list(result.metrics),
        wall_time_s=result.wall_time_s,
        env_steps=result.env_steps,
        grad_steps=result.grad_steps,
        summary={
            "stage_seconds": dict(result.timing),
            "episodes": result.episodes,
            "resumed_from": result.resumed_from,
        },
    )


DQN = register_agent_kind(
    AgentKind(
        name="dqn",
        description="double DQN (Paper D Alg. 5, Fig. 2 network)",
        trainable=True,
        resolve=_dqn_resolve,
        build=_dqn_build,
        observation=lambda params: params.get("observation", "observed"),
        env_kinds=None,  # any env kind with discrete actions, car-set or flat observations
        actions=("discrete",),
        observation_forms=("car_set", "flat"),
        train=_dqn_train,
        train_group=_dqn_train_group,
        train_family="dqn",
        resumable=True,
        train_step_cost=dqn_step_cost(0.3e-3, 0.7e-3),
        preload=("tram.agents.dqn.train",),
    )
)
