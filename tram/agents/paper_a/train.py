"""Train Paper A's agents with the DQN family's loop (`tram.agents.dqn.train.train_group`).

    stg_dqn   the loop as it is, with the Paper A network (eqs. A.9-A.12, A.14) and its agent
    stg_drqn  the loop with the recurrent network (A.13), the sequence replay (windows of
              seq_len transitions of one episode) and the DRQN learner (loss on the last
              step); acting carries each environment's LSTM state, reset at its episodes'
              starts

Seeding, environments, scaling, epsilon schedule, evaluations, learning-curve metrics, seed
groups and snapshots are the DQN loop's, so a Paper A training reads like a Paper D one.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tram.agents.dqn.train import Recipe, TrainResult, train_group
from tram.agents.paper_a.agent import DRQNAgent, PaperADQNAgent
from tram.agents.paper_a.config import DRQNConfig, PaperAConfig
from tram.agents.paper_a.learner import DRQNLearner
from tram.agents.paper_a.network import build_paper_a_network
from tram.agents.paper_a.replay import SequenceReplay
from tram.contract.envs import EnvKind


def _sequence_replay(cfg: DRQNConfig, obs_dim: int, n_actions, members: int, num_envs: int):
    return SequenceReplay(
        cfg.replay_size, obs_dim, num_envs, cfg.seq_len, n_actions, members=members
    )


def recipe(config: PaperAConfig) -> Recipe:
    """The DQN loop's parts for `config`: a DRQNConfig trains the DRQN, a PaperAConfig the DQN."""
    if isinstance(config, DRQNConfig):
        return Recipe(
            network=build_paper_a_network,
            learner=DRQNLearner,
            replay=_sequence_replay,
            agent=DRQNAgent,
        )
    return Recipe(network=build_paper_a_network, agent=PaperADQNAgent)


def check_env(env_kind: EnvKind) -> None:
    if env_kind.observation_form != "car_set" or env_kind.actions != "discrete":
        raise ValueError(
            f"Paper A's agents need a car-set observation and discrete actions; env kind "
            f"{env_kind.name!r} has a {env_kind.observation_form} observation and "
            f"{env_kind.actions} actions"
        )


def train_paper_a(
    config: PaperAConfig,
    env_kind: EnvKind,
    env_params: dict[str, Any] | None,
    *,
    seeds: Sequence[int],
    observation: str,
    total_env_steps: int,
    checkpoint_paths: Sequence[str | Path],
    **kw: Any,
) -> list[TrainResult]:
    """Train the stg_dqn (PaperAConfig) or stg_drqn (DRQNConfig) agent of each seed, in one
    execution over a member axis (`train_group`'s keywords: on_progress, env_factory,
    snapshot)."""
    check_env(env_kind)
    return train_group(
        config,
        env_kind,
        env_params,
        seeds=seeds,
        observation=observation,
        total_env_steps=total_env_steps,
        checkpoint_paths=checkpoint_paths,
        recipe=recipe(config),
        **kw,
    )
