"""Agent kinds that experiments.toml may name.

A kind knows how to validate and resolve its parameters (filling every default so run keys
are canonical), which env kinds it supports, whether it trains, which evaluation-time
thresholds it accepts, and how to build a batched `Agent` for evaluation from a checkpoint.
Training and building receive the env kind (`tram.runner.envs.EnvKind`: factory, observation
layout, scaler, outcomes) with the scenario's resolved params; no kind builds a simulator's
parameter class itself.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class TrainOutput:
    """What a training job hands back to the coordinator (workers never touch the database)."""

    checkpoint: Path
    metrics: list[tuple[int, str, float]] = field(default_factory=list)
    wall_time_s: float = 0.0
    env_steps: int = 0
    grad_steps: int = 0
    summary: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AgentKind:
    name: str
    description: str
    trainable: bool
    resolve: Callable[[dict, dict], tuple[dict, dict]]
    #: (params, layout, checkpoint, thresholds, env=EnvKind, env_params=, episode_seed=) -> Agent
    build: Callable[..., Any]
    #: resolved params -> the env kind's observation variant the agent consumes
    observation: Callable[[dict], str]
    #: names of the env kinds it can act in; experiments.toml pairing it with another fails
    env_kinds: tuple[str, ...]
    thresholds: tuple[str, ...] = ()
    #: axis -> (lowest, highest) value it accepts, inclusive; experiments.toml is checked
    #: against it when loaded, so a value out of range is never planned
    threshold_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: (params, train, env=EnvKind, env_params=, seed=, total_env_steps=, checkpoint_path=,
    #: on_progress=) -> TrainOutput
    train: Callable[..., TrainOutput] | None = None
    #: (params, train, env=, env_params=, seeds=[...], total_env_steps=, checkpoint_paths=[...],
    #: on_progress=) -> [TrainOutput per seed]: trains seeds in one execution over a member
    #: axis; a seed's result must equal its lone training's (within float tolerance).
    train_group: Callable[..., list[TrainOutput]] | None = None
    #: train/train_group accept snapshot_path= and snapshot_every= (resumable training)
    resumable: bool = False
    #: True when the agent evaluates another agent's trained weights (QMDP, QMDP-IE).
    uses_weights_from: bool = False
    #: names of the extra per-episode values its agents report (`Agent.episode_values`)
    episode_values: tuple[str, ...] = ()
    #: The family whose `[profiles.X.train.<family>]` overrides apply to it: kinds of one
    #: family share a `train` schema (every DQN-trained kind is "dqn"), so a new learner is
    #: never handed another family's keys.
    train_family: str | None = None
    #: (one evaluation's thresholds, its episode count) -> their canonical form, for values
    #: resolved when the evaluation runs (rpf: c_v_safe = "auto" -> percentile and episodes)
    plan_thresholds: Callable[[dict, int], dict] | None = None
    #: thresholds -> whether such an evaluation stores per-decision detector scores (rpf
    #: without the criterion: metric "cv_chosen"); `tram eval` then also runs its
    #: in-distribution counterpart, the AUROC's negatives
    stores_scores: Callable[[dict], bool] | None = None
    #: resolved train table -> seconds per training env step on one core: the scheduler's
    #: estimate before any run of the kind is recorded (tram/runner/schedule.py), so that a
    #: fresh database still starts its longest trainings first
    train_step_cost: Callable[[dict], float] | None = None

    def out_of_range(self, axis: str, values) -> tuple[float, float, float] | None:
        """(value, lowest, highest) of the first number on `axis` outside the range this kind
        declares for it (words such as "auto" are not numbers; NaN is never in range), else
        None: the one check of experiments.toml's thresholds and `tram eval`'s."""
        if axis not in self.thresholds or axis not in self.threshold_ranges:
            return None
        lo, hi = self.threshold_ranges[axis]
        for v in values:
            if not isinstance(v, str) and not lo <= v <= hi:
                return v, lo, hi
        return None


def _kwargs_resolver(cls_path: str) -> Callable[[dict, dict], tuple[dict, dict]]:
    """Resolve keyword params of a scripted agent against its constructor's defaults."""

    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        cls = _import(cls_path)
        sig = inspect.signature(cls.__init__)
        accepted = {
            n: p.default
            for n, p in sig.parameters.items()
            if n not in ("self", "layout")
            and p.default is not p.empty
            and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
        }
        for key in params:
            if key not in accepted:
                raise ValueError(f"unknown param '{key}' (valid: {', '.join(accepted) or 'none'})")
        if train:
            raise ValueError("scripted agents take no 'train' table")
        return {**accepted, **params}, {}

    return resolve


def _import(path: str):
    module, _, attr = path.rpartition(".")
    return getattr(__import__(module, fromlist=[attr]), attr)


def _scripted_build(cls_path: str):
    def build(
        params: dict,
        layout,
        checkpoint=None,
        thresholds=None,
        *,
        env=None,
        env_params=None,
        episode_seed=None,
    ):
        return _import(cls_path)(layout=layout, **params)

    return build


def _scripted(name: str, cls_path: str, description: str) -> AgentKind:
    # The scripted rules read Paper D's observation features and actions (take way / yield).
    return AgentKind(
        name=name,
        description=description,
        trainable=False,
        resolve=_kwargs_resolver(cls_path),
        build=_scripted_build(cls_path),
        observation=lambda params: "observed",
        env_kinds=("paperD",),
    )


# --- deep Q-learning -------------------------------------------------------------------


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


def _snapshot(path: Path | None, every: int):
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
        snapshot=_snapshot(snapshot_path, snapshot_every),
    )
    return _train_output(result)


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
        snapshot=_snapshot(snapshot_path, snapshot_every),
    )
    return [_train_output(r) for r in results]


def _train_output(result) -> TrainOutput:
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


# --- Ensemble RPF (Paper C §2.2-2.3) -------------------------------------------------------


def _rpf(name: str) -> Callable:
    """tram.agents.ensemble.kind.<name>, imported on first call (it loads torch)."""

    def call(*args, **kwargs):
        from tram.agents.ensemble import kind

        return getattr(kind, name)(*args, **kwargs)

    return call


def _rpf_plan_thresholds(thresholds: dict, episodes: int) -> dict:
    from tram.agents.ensemble.calibration import plan_thresholds

    return plan_thresholds(thresholds, episodes)


def _rpf_stores_scores(thresholds: dict) -> bool:
    """As `tram.agents.ensemble.kind.build`: without the criterion (c_v_safe = inf)."""
    import math

    from tram.agents.ensemble.criterion import DEFAULT_CV_SAFE

    v = thresholds.get("c_v_safe", DEFAULT_CV_SAFE)
    return "c_v_safe_auto" not in thresholds and isinstance(v, float) and math.isinf(v)


# --- belief-state agents (Paper D §3.3) ---------------------------------------------------
# tram.agents.belief_agents imports torch (about a second): load it only when a kind is used,
# so validating experiments.toml stays fast.


def _dqn_step_cost(env_s: float, grad_s: float) -> Callable[[dict], float]:
    """Seconds per env step of a DQN-family training: acting and simulating, plus one gradient
    step's cost per grad_steps_per_env_step (measured on the quick profile, 2 shared cores;
    docs/results/throughput.md)."""
    return lambda train: env_s + grad_s * float(train.get("grad_steps_per_env_step", 1.0))


def _belief():
    import tram.agents.belief_agents as belief

    return belief


def _belief_kind(
    name: str,
    description: str,
    trainable: bool,
    thresholds: tuple = (),
    uses_weights_from: bool = False,
    threshold_ranges: dict | None = None,
    train_step_cost: Callable[[dict], float] | None = None,
) -> AgentKind:
    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        return _belief()._resolver(trainable)(params, train)

    def build(*args, **kwargs):
        return _belief()._build(name)(*args, **kwargs)

    def train_fn(*args, **kwargs) -> TrainOutput:
        return _belief()._train(name)(*args, **kwargs)

    # The particle filter tracks Paper D's intersection cars (IDM with two intentions).
    return AgentKind(
        name=name,
        description=description,
        trainable=trainable,
        resolve=resolve,
        build=build,
        observation=lambda params: "observed",
        env_kinds=("paperD",),
        thresholds=thresholds,
        threshold_ranges=threshold_ranges or {},
        train=train_fn if trainable else None,
        uses_weights_from=uses_weights_from,
        train_family="dqn" if trainable else None,
        train_step_cost=train_step_cost,
    )


AGENT_KINDS: dict[str, AgentKind] = {
    k.name: k
    for k in (
        _scripted(
            "always_take_way",
            "tram.agents.scripted.AlwaysTakeWay",
            "always choose take way (a = a_free, eq. D.10)",
        ),
        _scripted(
            "always_yield",
            "tram.agents.scripted.AlwaysYield",
            "always choose yield (stop at the intersection, eq. D.9)",
        ),
        _scripted(
            "time_gap",
            "tram.agents.scripted.TimeGapRule",
            "take way only if no observed car's arrival window overlaps ego's",
        ),
        AgentKind(
            name="dqn",
            description="double DQN (Paper D Alg. 5, Fig. 2 network)",
            trainable=True,
            resolve=_dqn_resolve,
            build=_dqn_build,
            observation=lambda params: params.get("observation", "observed"),
            env_kinds=("paperD", "paperC"),
            train=_dqn_train,
            train_group=_dqn_train_group,
            train_family="dqn",
            resumable=True,
            train_step_cost=_dqn_step_cost(0.3e-3, 0.7e-3),
        ),
        AgentKind(
            name="rpf",
            description="Ensemble RPF with the confidence criterion "
            "(Paper C Alg. 2, eq. C.6; Table 2)",
            trainable=True,
            resolve=_rpf("resolve"),
            build=_rpf("build"),
            observation=lambda params: params.get("observation", "observed"),
            env_kinds=("paperC",),
            thresholds=("c_v_safe", "cv_mean_floor"),
            threshold_ranges={"c_v_safe": (0.0, float("inf"))},  # inf: no criterion
            train=_rpf("train"),
            episode_values=("fallback_used", "cv_mean", "cv_max"),
            train_family="rpf",
            train_step_cost=_dqn_step_cost(0.5e-3, 23e-3),  # K = 10 members a step
            plan_thresholds=_rpf_plan_thresholds,
            stores_scores=_rpf_stores_scores,
        ),
        _belief_kind(
            "qpf",
            "QPF: DQN over the whole particle set, mean layer (Paper D Fig. 3)",
            trainable=True,
            train_step_cost=_dqn_step_cost(0.4e-3, 19e-3),  # 100 particles a belief
        ),
        _belief_kind(
            "qid",
            "QID: DQN on the observation plus the intention marginal (D.19)",
            trainable=True,
            train_step_cost=_dqn_step_cost(0.3e-3, 0.6e-3),
        ),
        _belief_kind(
            "qmdp",
            "QMDP: Oracle DQN weights on every particle, Q averaged (D.20)",
            trainable=False,
            uses_weights_from=True,
        ),
        _belief_kind(
            "qmdp_ie",
            "QMDP-IE: Oracle DQN weights on the thresholded intention estimate (D.21)",
            trainable=False,
            thresholds=("zeta_threshold",),
            threshold_ranges={"zeta_threshold": (0.0, 1.0)},  # a probability (eq. D.21)
            uses_weights_from=True,
        ),
    )
}


def agent_kinds() -> dict[str, AgentKind]:
    return AGENT_KINDS


def train_families() -> set[str]:
    return {k.train_family for k in AGENT_KINDS.values() if k.train_family}


def validate_agent(kind: str, params: dict, train: dict) -> tuple[dict, dict]:
    return AGENT_KINDS[kind].resolve(params, train)
