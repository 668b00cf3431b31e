"""The agent kinds of Paper A: `stg_dqn` (a DQN on a single observation) and `stg_drqn` (the
DRQN, §5.4), each with the network of eqs. A.9-A.12 (A.13 the LSTM), on any env kind with a
car-set observation and discrete actions (the `stg` intersection of Paper A, Papers C and D).

Their `train` tables are `DQNConfig`'s keys plus Paper A's (tram.agents.paper_a.config):
`shared`, `experience_replay`, `car_ego_dim`, and for stg_drqn `seq_len`, `lstm_hidden`;
`dropout` and `q_masking` (the mask of info["action_mask"] instead of the env's penalty for an
invalid action) are the family's own. Both belong to the "dqn" training family, so a profile's
`train.dqn` table applies to them too.
"""

from __future__ import annotations

from pathlib import Path

from tram.agents.dqn.kinds import dqn_step_cost, snapshot, train_output
from tram.contract.agents import AgentKind, TrainOutput, register_agent_kind


def _config_type(kind: str):
    from tram.agents.paper_a.config import DRQNConfig, PaperAConfig

    return DRQNConfig if kind == "stg_drqn" else PaperAConfig


def _resolve(kind: str):
    """(params, train) -> resolved: as the dqn kind's (`observation` a param, every train key
    filled in), with the kind's own table."""

    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        params = dict(params)
        observation = params.pop("observation", "observed")
        if not isinstance(observation, str):
            raise TypeError(
                f"param 'observation' must be a string (an observation variant of the "
                f"scenario's env kind), got {observation!r}"
            )
        merged = _config_type(kind).from_dict({**params, **train}).to_dict()
        return {"observation": observation, **{k: merged[k] for k in merged if k in params}}, merged

    return resolve


def _build(
    params: dict,
    layout,
    checkpoint=None,
    thresholds=None,
    *,
    env=None,
    env_params=None,
    episode_seed=None,
):
    from tram.agents.paper_a.agent import load

    if checkpoint is None:
        raise ValueError("a Paper A agent (stg_dqn, stg_drqn) needs a trained checkpoint")
    return load(checkpoint)


def _train_group(kind: str):
    def train_group(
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
        from tram.agents.paper_a.train import train_paper_a

        results = train_paper_a(
            _config_type(kind).from_dict(train),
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

    return train_group


def _train(kind: str):
    group = _train_group(kind)

    def train(params: dict, train: dict, *, seed: int, checkpoint_path: Path, **kw) -> TrainOutput:
        return group(params, train, seeds=[seed], checkpoint_paths=[checkpoint_path], **kw)[0]

    return train


def _kind(name: str, description: str, grad_s: float) -> AgentKind:
    return register_agent_kind(
        AgentKind(
            name=name,
            description=description,
            trainable=True,
            resolve=_resolve(name),
            build=_build,
            observation=lambda params: params.get("observation", "observed"),
            env_kinds=None,  # any env kind with discrete actions and a car-set observation
            actions=("discrete",),
            observation_forms=("car_set",),
            train=_train(name),
            train_group=_train_group(name),
            train_family="dqn",
            resumable=True,
            train_step_cost=dqn_step_cost(0.3e-3, grad_s),
            preload=("tram.agents.paper_a.train",),
        )
    )


# gradient step costs at the defaults (batch 32, dropout 0.2) from bench/bench_drqn.py on one
# of 2 shared cores: ~400 DQN and ~120 DRQN steps/s
STG_DQN = _kind(
    "stg_dqn",
    "Paper A's DQN on a single observation (shared per-car layers, eqs. A.9-A.12, A.14)",
    2.5e-3,
)
STG_DRQN = _kind(
    "stg_drqn",
    "Paper A's DRQN (eqs. A.9-A.14): an LSTM trained on sequences of 4, loss on the last",
    8.0e-3,
)


# Scripted baselines on the STG intersection: what a fixed rule reaches (tram's calibration).
from tram.agents.scripted_kind import scripted_kind  # noqa: E402

for _name, _cls, _what in (
    ("stg_keep_speed", "KeepSpeed", "always keep the set speed (alpha_1), whatever crosses"),
    ("stg_time_gap", "TimeGap", "stop for a car whose arrival is within `margin` s of ego's"),
):
    register_agent_kind(
        scripted_kind(_name, f"tram.agents.paper_a.scripted.{_cls}", _what, env_kinds=("stg",))
    )
