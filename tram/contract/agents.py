"""Agent kinds: what the generic layers know of a policy that experiments.toml may name.

A kind knows how to validate and resolve its parameters (filling every default so run keys
are canonical), which env kinds it supports, whether it trains, which evaluation-time
thresholds it accepts, and how to build a batched `Agent` for evaluation from a checkpoint.
Training and building receive the env kind (`tram.contract.envs.EnvKind`: factory, observation
layout, scaler, outcomes) with the scenario's resolved params; no kind builds a simulator's
parameter class itself. A paper registers its kinds with `register_agent_kind(...)` in a module
its plug-in names in `agent_modules` (tram.contract.plugins).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tram.contract import plugins


@dataclass
class TrainOutput:
    """What a training job hands back to the coordinator (workers never touch the database).

    `checkpoint` is what the training wrote from the path it was handed (`checkpoint_path`): a
    file at that path (recorded as `<key>.pt`), that path plus a suffix (`np.savez` adds
    `.npz`: recorded as `<key>.npz`), or a directory (recorded as `<key><suffix>`).
    """

    checkpoint: Path
    metrics: list[tuple[int, str, float]] = field(default_factory=list)
    wall_time_s: float = 0.0
    env_steps: int = 0
    grad_steps: int = 0
    summary: dict[str, Any] = field(default_factory=dict)
    #: what the metrics' step counts: "env_steps" (the DQN family's evaluations every N env
    #: steps) or "episodes" (an online learner's per-episode curve); recorded in the run's
    #: summary, it labels the x axis of `tram report --curves`
    metric_unit: str = "env_steps"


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
    #: names of the env kinds it can act in; None: every env kind whose actions and
    #: observation form it handles (`actions`, `observation_forms`); experiments.toml pairing
    #: it with another fails
    env_kinds: tuple[str, ...] | None
    thresholds: tuple[str, ...] = ()
    #: axis -> (lowest, highest) value it accepts, inclusive; experiments.toml is checked
    #: against it when loaded, so a value out of range is never planned
    threshold_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: (params, train, env=EnvKind, env_params=, seed=, total_env_steps=, checkpoint_path=,
    #: on_progress=) -> TrainOutput; a training whose agent says `train_from` (experiments.toml)
    #: also gets sources={role: [artifact path of each source run, in the order listed]}, and
    #: only a train that names a `sources` parameter may be given one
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
    #: the action kinds and observation forms of the env kinds it can act in (EnvKind.actions,
    #: EnvKind.observation_form), where `env_kinds` is None
    actions: tuple[str, ...] = ("discrete",)
    observation_forms: tuple[str, ...] = ("car_set", "flat")
    #: False for an online learner whose result is its training curve (regret, return): the
    #: plan makes no evaluation jobs for it
    evaluates: bool = True
    #: modules a worker imports before its first job of this kind (torch, a simulator), so a
    #: numpy-only paper's workers import neither torch nor another paper
    preload: tuple[str, ...] = ()
    #: distributions whose versions every run of this kind records (e.g. cvxpy, clarabel)
    packages: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.evaluates and not self.trainable:
            raise ValueError(
                f"agent kind {self.name!r}: evaluates=False (an online learner, whose result is "
                "its training) needs trainable=True"
            )

    def supports(self, env) -> bool:
        """Whether it can act in env kind `env` (a tram.contract.envs.EnvKind)."""
        if self.env_kinds is not None:
            return env.name in self.env_kinds
        return env.actions in self.actions and env.observation_form in self.observation_forms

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


AGENT_KINDS: dict[str, AgentKind] = {}


def register_agent_kind(kind: AgentKind) -> AgentKind:
    """Make `kind` available to experiments.toml's `kind = "<name>"` (one call per kind)."""
    if kind.name in AGENT_KINDS and AGENT_KINDS[kind.name] is not kind:
        raise ValueError(f"agent kind {kind.name!r} is already registered")
    AGENT_KINDS[kind.name] = kind
    return kind


def agent_kinds() -> dict[str, AgentKind]:
    """Every agent kind the plug-ins register (their agent modules are imported on first call)."""
    plugins.load("agent")
    return AGENT_KINDS


def train_families() -> set[str]:
    return {k.train_family for k in agent_kinds().values() if k.train_family}


def validate_agent(kind: str, params: dict, train: dict) -> tuple[dict, dict]:
    return agent_kinds()[kind].resolve(params, train)
