"""Expand an experiment into jobs, each keyed by the sha256 of its canonical config.

Train jobs produce checkpoints; eval jobs consume them. A threshold axis (zeta_threshold,
c_v_safe) multiplies eval jobs only: one checkpoint is evaluated at many thresholds and never
retrained for one. Two experiments that need the same job share its key, hence its result.
A training whose agent says `train_from` depends on its source trainings (same seed, same
profile; of any scenario): their keys are in its config under "train_from", so in its key. An
online learner (`AgentKind.evaluates` False) gets no evaluation: its training is its result.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
from dataclasses import dataclass, field
from typing import Any

from tram.config.experiments import (  # noqa: F401 (ENV_STEPS_KEY: planning's name for it)
    ENV_STEPS_KEY,
    AgentSpec,
    ExperimentsFile,
    ProfileSpec,
    ScenarioSpec,
    check_env_steps,
    merged_train,
    takes_sources,
    train_layers,
)
from tram.contract.agents import agent_kinds
from tram.contract.envs import env_kinds
from tram.errors import ConfigError

#: Evaluation episodes are drawn from a stream disjoint from any training seed, shared by
#: every agent of the same seed so that agents are compared on the same episodes.
EVAL_SEED_OFFSET = 1_000_003


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def config_key(config: dict[str, Any]) -> str:
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()


def eval_seed(seed: int) -> int:
    return EVAL_SEED_OFFSET + seed


@dataclass(frozen=True)
class Job:
    key: str
    kind: str  # "train" | "eval"
    experiment: str
    agent: str
    agent_kind: str
    scenario: str
    seed: int
    config: dict[str, Any]
    thresholds: dict[str, float] = field(default_factory=dict)
    #: (role, key) of every job this one needs done first; role "weights" is the checkpoint an
    #: evaluation loads; a training's train_from roles name the trainings it starts from.
    deps: tuple[tuple[str, str], ...] = ()
    #: Train jobs that differ only in seed share a group: the coordinator may train them in one
    #: execution (one learner over a member axis) when their kind can. Not part of the key.
    group: str | None = None

    @property
    def depends_on(self) -> str | None:
        """The job whose checkpoint this one evaluates."""
        return dict(self.deps).get("weights")

    def row(self) -> dict[str, Any]:
        """Columns of the runs table."""
        return {
            "key": self.key,
            "kind": self.kind,
            "experiment": self.experiment,
            "agent": self.agent,
            "agent_kind": self.agent_kind,
            "scenario": self.scenario,
            "seed": self.seed,
            "thresholds": self.thresholds,
            "config": self.config,
            "depends_on": self.depends_on,
        }

    def dep_rows(self) -> list[tuple[str, str, str]]:
        """Rows of the run_deps link table: (run_key, dep_key, role)."""
        return [(self.key, dep, role) for role, dep in self.deps]


def _resolved_env(s: ScenarioSpec) -> dict[str, Any]:
    return {"kind": s.env, "params": env_kinds()[s.env].resolve(s.params)}


def _resolved_agent(a: AgentSpec, profile: ProfileSpec) -> tuple[dict[str, Any], int]:
    """The agent's resolved config under the profile, and its training env steps (the merge
    experiments.toml's loading checks too: `train_layers`, `merged_train`)."""
    kind = agent_kinds()[a.kind]
    train, env_steps = merged_train(train_layers(a, profile), profile)
    try:
        check_env_steps(env_steps, profile)
        params, train = kind.resolve(a.params, train)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"agent '{a.name}' with profile '{profile.name}': {exc}") from None
    return {"name": a.name, "kind": a.kind, "params": params, "train": train}, env_steps


def plan(file: ExperimentsFile, experiment: str, profile: str | None = None) -> list[Job]:
    """All jobs of an experiment under a profile, train jobs first, in a stable order."""
    exp = file.experiment(experiment)
    prof = file.profile(profile or exp.profile)
    n_seeds = prof.experiment_max_seeds.get(exp.name, prof.max_seeds)
    seeds = exp.seeds[:n_seeds] if n_seeds else exp.seeds
    train_jobs: dict[str, Job] = {}
    eval_jobs: list[Job] = []
    # Resolved once per agent and per scenario (a plan of many seeds would resolve the same
    # ones for each); every job gets its own copy.
    agent_of = functools.cache(lambda a: _resolved_agent(file.agents[a], prof))
    env_of = functools.cache(lambda sc: _resolved_env(file.scenarios[sc]))

    def resolved_agent(a: AgentSpec) -> tuple[dict[str, Any], int]:
        config, env_steps = agent_of(a.name)
        return copy.deepcopy(config), env_steps

    def resolved_env(sc: ScenarioSpec) -> dict[str, Any]:
        return copy.deepcopy(env_of(sc.name))

    visiting: list[tuple[str, str]] = []

    def train_job(agent: AgentSpec, scenario: ScenarioSpec, seed: int) -> Job:
        source = file.scenarios[scenario.trained_on] if scenario.trained_on else scenario
        resolved, env_steps = resolved_agent(agent)
        deps: list[tuple[str, str]] = []
        train_from: dict[str, list[str]] = {}
        node = (agent.name, source.name)
        if node in visiting:  # through a scenario's train_from (agents' own: checked at load)
            cycle = " -> ".join(f"{a}@{s}" for a, s in [*visiting[visiting.index(node) :], node])
            raise ConfigError(
                f"{file.path}: train_from makes a cycle of trainings: {cycle}",
                "a training cannot start from itself, directly or through others",
            )
        visiting.append(node)
        roles = dict(source.train_from) if takes_sources(agent_kinds()[agent.kind]) else {}
        roles.update(agent.train_from)  # the agent's own role wins
        for role, pairs in roles.items():
            for src_agent, src_scenario in pairs:
                dep = train_job(file.agents[src_agent], file.scenarios[src_scenario], seed)
                train_from.setdefault(role, []).append(dep.key)
                deps.append((role, dep.key))
        config = {
            "job": "train",
            "agent": resolved,
            "env": resolved_env(source),
            "seed": seed,
            "total_env_steps": env_steps,
        }
        visiting.pop()
        if train_from:  # only then: every other training keeps its key
            config["train_from"] = train_from
        # A training from sources is one of a kind per seed (its sources differ): no group.
        group = None if train_from else config_key({**config, "seed": None})
        job = Job(
            key=config_key(config),
            kind="train",
            experiment=exp.name,
            agent=agent.name,
            agent_kind=agent.kind,
            scenario=source.name,
            seed=seed,
            config=config,
            deps=tuple(deps),
            group=group,
        )
        return train_jobs.setdefault(job.key, job)

    for agent_name, scen_name, seed in itertools.product(exp.agents, exp.scenarios, seeds):
        agent, scenario = file.agents[agent_name], file.scenarios[scen_name]
        kind = agent_kinds()[agent.kind]
        weights_agent = file.agents[agent.weights_from] if agent.weights_from else agent
        if kind.uses_weights_from and agent.weights_from is None:
            raise ConfigError(
                f"{file.path}: agent '{agent.name}' of kind '{agent.kind}' needs 'weights_from'",
                "name the trained agent whose weights it uses",
            )
        if not kind.evaluates:  # an online learner: its training's metrics are the result
            train_job(agent, scenario, seed)
            continue
        needs_weights = kind.trainable or kind.uses_weights_from
        dep = train_job(weights_agent, scenario, seed) if needs_weights else None
        axes = [ax for ax in kind.thresholds if ax in exp.thresholds]
        for values in itertools.product(*(exp.thresholds[ax] for ax in axes)):
            thresholds = dict(zip(axes, values))
            if kind.plan_thresholds is not None:  # e.g. rpf's c_v_safe = "auto"
                thresholds = kind.plan_thresholds(thresholds, prof.eval_episodes)
            config = {
                "job": "eval",
                "agent": resolved_agent(agent)[0],
                "env": resolved_env(scenario),
                "seed": seed,
                "episode_seed": eval_seed(seed),
                "episodes": prof.eval_episodes,
                "thresholds": thresholds,
                "weights": dep.key if dep else None,
            }
            eval_jobs.append(
                Job(
                    key=config_key(config),
                    kind="eval",
                    experiment=exp.name,
                    agent=agent.name,
                    agent_kind=agent.kind,
                    scenario=scenario.name,
                    seed=seed,
                    config=config,
                    thresholds=thresholds,
                    deps=(("weights", dep.key),) if dep else (),
                )
            )
    unique_evals = list({j.key: j for j in eval_jobs}.values())
    jobs = list(train_jobs.values()) + unique_evals
    for inc in exp.include:  # their jobs too, under this profile, each job once
        seen = {j.key for j in jobs}
        more = [j for j in plan(file, inc, prof.name) if j.key not in seen]
        jobs = (
            [j for j in jobs if j.kind == "train"]
            + [j for j in more if j.kind == "train"]
            + [j for j in jobs + more if j.kind == "eval"]
        )
    return jobs
