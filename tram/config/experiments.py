"""Load and validate experiments.toml.

The file has four tables: `profiles` (budgets), `scenarios` (environment configurations),
`agents` (policies and their hyperparameters) and `experiments` (grids over those). Every
error names the file, the key and what would be valid, so a typo costs one line to fix.
Pairings are checked too: an experiment's agent must support the env kind of each of its
scenarios and consume one of that kind's observation variants, and `weights_from` belongs
only to kinds that evaluate another agent's trained weights. An agent's `train_from` names the
trainings its own training starts from (transfer from source tasks):

    [agents.transfer]
    kind = "..."
    train_from = { sources = [ { agent = "a", scenario = "task1" },
                               { agent = "a", scenario = "task2" } ] }

Each role (here `sources`) lists (agent, scenario) pairs; the training of (transfer, scenario,
seed) depends on the training of each pair with the same seed and profile, and its kind's
`train` receives their artifacts as sources={role: [path, ...]} in that order. A scenario may
say the same (`[scenarios.target] train_from = {...}`): then every training on it by a kind
that takes sources starts from those (Paper E: a target task's source models, whatever the
transfer algorithm); an agent's own role of the same name wins.
"""

from __future__ import annotations

import inspect
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tram.errors import ConfigError

#: Budget fields a profile may override, with their types and defaults.
PROFILE_FIELDS: dict[str, tuple[type, Any]] = {
    "description": (str, ""),
    "eval_episodes": (int, 100),  # final evaluation episodes per (agent, scenario, seed)
    "eval_batch": (int, 256),  # environments stepped in lockstep during evaluation
    "train_env_steps": (int, 10_000),  # environment steps per training run
    "max_seeds": (int, 0),  # 0 = all seeds of the experiment; n = the first n
    # max_seeds for named experiments: { paperE = 0 } runs all ten of Paper E's novel tasks
    # (its seeds) under a profile that runs 3 seeds of the others
    "experiment_max_seeds": (dict, {}),
    # train up to this many seeds of one agent in one execution (a member axis), where the
    # agent kind can; every seed stays its own run, with the result it would have alone
    "seed_group": (int, 1),
    # resumable trainings save their whole state every this many env steps (0: never), so a
    # killed sweep repeats at most this much of a training; not part of any run key
    "snapshot_every": (int, 50_000),
    # overrides per training family: { dqn = { key = value } } for every DQN-trained agent
    "train": (dict, {}),
    "agent_train": (dict, {}),  # per-agent overrides on top: { agent-name = { key = value } }
}

SCENARIO_FIELDS = {
    "env": str,
    "params": dict,
    "trained_on": str,
    "description": str,
    "train_from": dict,
}
AGENT_FIELDS = {
    "kind": str,
    "params": dict,
    "train": dict,
    "paper_label": str,
    "description": str,
    "weights_from": str,
    "train_from": dict,
}
#: Keys of one source in `agents.<name>.train_from.<role>`.
SOURCE_FIELDS = {"agent": str, "scenario": str}
#: A train_from role names what the sources are for; "weights" is an evaluation's checkpoint.
ROLE_NAME = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
RESERVED_ROLES = ("weights",)
EXPERIMENT_FIELDS = {
    "agents": list,
    "scenarios": list,
    "seeds": list,
    "profile": str,
    "thresholds": dict,
    "description": str,
    "include": list,
}
TOP_LEVEL = ("profiles", "scenarios", "agents", "experiments")


@dataclass(frozen=True)
class ProfileSpec:
    name: str
    description: str = ""
    eval_episodes: int = 100
    eval_batch: int = 256
    train_env_steps: int = 10_000
    max_seeds: int = 0
    experiment_max_seeds: dict[str, int] = field(default_factory=dict)
    seed_group: int = 1
    snapshot_every: int = 50_000
    train: dict[str, Any] = field(default_factory=dict)
    agent_train: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class ScenarioSpec:
    name: str
    env: str
    params: dict[str, Any]
    trained_on: str | None = None
    description: str = ""
    #: role -> ((source agent, source scenario), ...): what every training on this scenario
    #: by a kind that takes sources starts from (an agent's own train_from role wins)
    train_from: dict[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class AgentSpec:
    name: str
    kind: str
    params: dict[str, Any]
    train: dict[str, Any]
    paper_label: str | None = None
    weights_from: str | None = None
    description: str = ""
    #: role -> ((source agent, source scenario), ...): trainings this agent's training starts
    #: from, each of the same seed under the same profile
    train_from: dict[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class ExperimentSpec:
    name: str
    agents: list[str]
    scenarios: list[str]
    seeds: list[int]
    profile: str = "quick"
    #: numbers, or words an agent kind resolves at evaluation time (c_v_safe = "auto")
    thresholds: dict[str, list[float | str]] = field(default_factory=dict)
    description: str = ""
    #: other experiments whose grids this one also runs (under its profile): one sweep and
    #: one report context for a paper made of several grids (Paper E's ablation); an
    #: experiment of includes only has no agents, scenarios or seeds of its own (`thesis`)
    include: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class ExperimentsFile:
    path: Path
    profiles: dict[str, ProfileSpec]
    scenarios: dict[str, ScenarioSpec]
    agents: dict[str, AgentSpec]
    experiments: dict[str, ExperimentSpec]

    def experiment(self, name: str) -> ExperimentSpec:
        if name not in self.experiments:
            raise ConfigError(
                f"{self.path}: unknown experiment '{name}'",
                f"valid: {', '.join(sorted(self.experiments))}",
            )
        return self.experiments[name]

    def profile(self, name: str) -> ProfileSpec:
        if name not in self.profiles:
            raise ConfigError(
                f"{self.path}: unknown profile '{name}'",
                f"valid: {', '.join(sorted(self.profiles))}",
            )
        return self.profiles[name]


def _type_name(t: type) -> str:
    return {dict: "table", list: "array", str: "string", int: "integer", float: "number"}.get(
        t, t.__name__
    )


def _check_table(
    path: Path, where: str, table: Any, fields: dict[str, type], required: tuple[str, ...] = ()
) -> None:
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{where}] must be a table")
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(
                f"{path}: unknown key '{where}.{key}'", f"valid keys: {', '.join(fields)}"
            )
        want = fields[key]
        ok = isinstance(value, want) and not (want is int and isinstance(value, bool))
        if not ok:
            raise ConfigError(
                f"{path}: '{where}.{key}' must be a {_type_name(want)}, "
                f"got {type(value).__name__} {value!r}"
            )
    for key in required:
        if key not in table:
            raise ConfigError(f"{path}: missing key '{where}.{key}'", "add it to the table")


def _check_names(
    path: Path, where: str, names: list[Any], known: dict[str, Any], what: str
) -> None:
    for n in names:
        if not isinstance(n, str) or n not in known:
            raise ConfigError(
                f"{path}: '{where}' names unknown {what} {n!r}",
                f"valid: {', '.join(sorted(known)) or '(none defined)'}",
            )


def _check_weights(path: Path, a: AgentSpec, agents: dict[str, AgentSpec]) -> None:
    """`weights_from` is set exactly on kinds that evaluate another agent's trained weights."""
    from tram.contract.agents import agent_kinds

    kinds = agent_kinds()
    users = ", ".join(k for k, v in kinds.items() if v.uses_weights_from) or "none"
    if a.weights_from is None:
        if kinds[a.kind].uses_weights_from:
            raise ConfigError(
                f"{path}: agent '{a.name}' of kind '{a.kind}' needs 'agents.{a.name}.weights_from'",
                "name the trained agent whose weights it uses",
            )
        return
    if not kinds[a.kind].uses_weights_from:
        raise ConfigError(
            f"{path}: 'agents.{a.name}.weights_from' is set, but agent kind "
            f"'{a.kind}' takes no weights",
            f"remove it (kinds that use another agent's weights: {users})",
        )
    if a.weights_from not in agents:
        raise ConfigError(
            f"{path}: 'agents.{a.name}.weights_from' names unknown agent {a.weights_from!r}",
            f"valid: {', '.join(sorted(agents))}",
        )
    source = agents[a.weights_from]
    if not kinds[source.kind].trainable:
        raise ConfigError(
            f"{path}: 'agents.{a.name}.weights_from' names agent "
            f"'{source.name}' of kind '{source.kind}', which trains no weights",
            "name an agent of a trainable kind",
        )


def _parse_train_from(
    path: Path, name: str, table: dict[str, Any], table_of: str = "agents"
) -> dict[str, tuple[tuple[str, str], ...]]:
    """`agents.<name>.train_from` (or `scenarios.<name>.train_from`) as role ->
    ((agent, scenario), ...), its form checked."""
    where = f"{table_of}.{name}.train_from"
    form = 'train_from = { <role> = [ { agent = "<agent>", scenario = "<scenario>" }, ... ] }'
    out: dict[str, tuple[tuple[str, str], ...]] = {}
    for role, sources in table.items():
        if not ROLE_NAME.match(role) or role in RESERVED_ROLES:
            raise ConfigError(
                f"{path}: '{where}.{role}' is not a role name",
                "name it in lower case letters, digits and _ (at most 32, not "
                f"{', '.join(RESERVED_ROLES)}), e.g. sources",
            )
        if not isinstance(sources, list) or not sources:
            raise ConfigError(
                f"{path}: '{where}.{role}' must be a non-empty array of sources, got {sources!r}",
                f"write {form}",
            )
        pairs = []
        for i, src in enumerate(sources):
            if not isinstance(src, dict):
                raise ConfigError(
                    f"{path}: '{where}.{role}[{i}]' must be a table, got {src!r}", f"write {form}"
                )
            _check_table(path, f"{where}.{role}[{i}]", src, SOURCE_FIELDS, ("agent", "scenario"))
            pairs.append((src["agent"], src["scenario"]))
        out[role] = tuple(pairs)
    return out


def takes_sources(kind) -> bool:
    """Whether a kind's `train` names a `sources` parameter (what train_from hands it)."""
    try:
        return "sources" in inspect.signature(kind.train).parameters
    except (TypeError, ValueError):  # a callable without a signature: let it try
        return True


def _check_train_from(
    path: Path,
    a: AgentSpec,
    agents: dict[str, AgentSpec],
    scenarios: dict[str, ScenarioSpec],
    observes: dict[str, str],
) -> None:
    """A training with `train_from` is of a kind that takes sources, and names trainings of
    known agents of trainable kinds on known scenarios they can act in, each once."""
    from tram.contract.agents import agent_kinds

    if not a.train_from:
        return
    kinds = agent_kinds()
    where = f"agents.{a.name}.train_from"
    kind = kinds[a.kind]
    if not kind.trainable:
        raise ConfigError(
            f"{path}: '{where}' is set, but agent kind '{a.kind}' does not train",
            "remove it: only a training starts from other trainings",
        )
    if not takes_sources(kind):
        raise ConfigError(
            f"{path}: '{where}' is set, but agent kind '{a.kind}' takes no sources "
            "(its train names no `sources` parameter)",
            "remove it, or use a kind that trains from other runs",
        )
    _check_sources(path, where, a.train_from, agents, scenarios, observes)


def _check_sources(
    path: Path,
    where: str,
    train_from: dict[str, tuple[tuple[str, str], ...]],
    agents: dict[str, AgentSpec],
    scenarios: dict[str, ScenarioSpec],
    observes: dict[str, str],
) -> None:
    """Every source of a train_from names a known trainable agent on a known scenario it can
    act in, each once."""
    from tram.contract.agents import agent_kinds

    kinds = agent_kinds()
    seen: set[tuple[str, str]] = set()
    for role, pairs in train_from.items():
        for i, (agent_name, scen_name) in enumerate(pairs):
            at = f"{where}.{role}[{i}]"
            if agent_name not in agents:
                raise ConfigError(
                    f"{path}: '{at}.agent' names unknown agent {agent_name!r}",
                    f"valid: {', '.join(sorted(agents))}",
                )
            if scen_name not in scenarios:
                raise ConfigError(
                    f"{path}: '{at}.scenario' names unknown scenario {scen_name!r}",
                    f"valid: {', '.join(sorted(scenarios)) or '(none defined)'}",
                )
            source = agents[agent_name]
            if not kinds[source.kind].trainable:
                raise ConfigError(
                    f"{path}: '{at}.agent' names agent '{agent_name}' of kind "
                    f"'{source.kind}', which trains nothing",
                    "name an agent of a trainable kind",
                )
            if (agent_name, scen_name) in seen:
                raise ConfigError(
                    f"{path}: '{at}' names agent '{agent_name}' on scenario '{scen_name}' "
                    "a second time",
                    "list each source training once",
                )
            seen.add((agent_name, scen_name))
            _check_pairing(path, at, source, scenarios[scen_name], agents, observes)


def _check_train_from_cycles(path: Path, agents: dict[str, AgentSpec]) -> None:
    """No training depends on itself through train_from. A source's own sources do not
    depend on the scenario it is trained on, so a cycle of agents is a cycle of trainings."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished

    def visit(name: str, trail: list[str]) -> None:
        state[name] = 1
        for pairs in agents[name].train_from.values():
            for src, _ in pairs:
                if state.get(src) == 1:
                    cycle = " -> ".join([*trail[trail.index(src) :], src])
                    raise ConfigError(
                        f"{path}: 'agents.{name}.train_from' makes a cycle: {cycle}",
                        "a training cannot start from itself, directly or through others",
                    )
                if state.get(src) is None:
                    visit(src, [*trail, src])
        state[name] = 2

    for name in agents:
        if state.get(name) is None:
            visit(name, [name])


def _check_pairing(
    path: Path,
    where: str,
    agent: AgentSpec,
    scenario: ScenarioSpec,
    agents: dict[str, AgentSpec],
    observes: dict[str, str],
) -> None:
    """The agent (and the agent whose weights it uses) supports the scenario's env kind and
    consumes one of its observation variants."""
    from tram.contract.agents import agent_kinds
    from tram.contract.envs import env_kinds

    env = env_kinds()[scenario.env]
    chain = [agent] + ([agents[agent.weights_from]] if agent.weights_from else [])
    for a in chain:
        kind = agent_kinds()[a.kind]
        if not kind.supports(env):
            supported = (
                f"its env kinds: {', '.join(kind.env_kinds) or 'none'}"
                if kind.env_kinds is not None
                else f"it acts in env kinds with actions {', '.join(kind.actions)} and "
                f"observation forms {', '.join(kind.observation_forms)}"
            )
            raise ConfigError(
                f"{path}: '{where}' pairs agent '{a.name}' (kind '{a.kind}') with "
                f"scenario '{scenario.name}' of env kind '{scenario.env}', which "
                f"kind '{a.kind}' does not support",
                supported,
            )
        if observes[a.name] not in env.observations:
            raise ConfigError(
                f"{path}: agent '{a.name}' observes {observes[a.name]!r}, which env "
                f"kind '{scenario.env}' (scenario '{scenario.name}') does not "
                "offer",
                f"valid: {', '.join(env.observations)}",
            )


def _refusing_table(name: str, table: dict) -> str:
    """The key path of the agent's table that does not resolve: its `train` table where its
    params resolve without it, else the agent's."""
    from tram.contract.agents import validate_agent

    if table.get("train"):
        try:
            validate_agent(table["kind"], table.get("params", {}), {})
        except (ValueError, TypeError):
            return f"agents.{name}"
        return f"agents.{name}.train"
    return f"agents.{name}"


#: Key of a profile's `train.<family>` / `agent_train.<agent>` tables that sets that training's
#: env steps instead of the profile's train_env_steps (one profile can give Paper D's DQNs and
#: Paper C's ensemble different budgets). It is a budget, not a hyperparameter: it reaches the
#: run key as total_env_steps, never the train table.
ENV_STEPS_KEY = "env_steps"


def train_layers(a: AgentSpec, profile: ProfileSpec) -> list[tuple[str, dict[str, Any]]]:
    """(key path, table) of every table an agent's train table is merged from under a
    profile, lowest precedence first: its own `train`, then (trainable kinds only) the
    profile's `train.<family>` of its kind's family and the profile's `agent_train.<agent>`."""
    from tram.contract.agents import agent_kinds

    kind = agent_kinds()[a.kind]
    layers = [(f"agents.{a.name}.train", a.train)]
    if kind.trainable:
        if kind.train_family and kind.train_family in profile.train:
            family = kind.train_family
            layers.append((f"profiles.{profile.name}.train.{family}", profile.train[family]))
        if a.name in profile.agent_train:
            layers.append(
                (f"profiles.{profile.name}.agent_train.{a.name}", profile.agent_train[a.name])
            )
    return layers


def merged_train(
    layers: list[tuple[str, dict[str, Any]]], profile: ProfileSpec
) -> tuple[dict[str, Any], Any]:
    """The train table `layers` merge into (a later layer's key wins), less ENV_STEPS_KEY,
    and the training's env steps: the last layer's ENV_STEPS_KEY, else the profile's
    train_env_steps (unchecked: see `check_env_steps`)."""
    train = {k: v for _, table in layers for k, v in table.items()}
    return train, train.pop(ENV_STEPS_KEY, profile.train_env_steps)


def check_env_steps(env_steps: Any, profile: ProfileSpec) -> None:
    if isinstance(env_steps, bool) or not isinstance(env_steps, int) or env_steps <= 0:
        raise ValueError(
            f"{ENV_STEPS_KEY} must be a positive integer, got {env_steps!r} "
            f"(e.g. {ENV_STEPS_KEY} = {profile.train_env_steps})"
        )


def _check_profile_train(path: Path, a: AgentSpec, profile: ProfileSpec) -> None:
    """The train table the profile gives agent `a` resolves, as planning will resolve it (the
    same merge: `train_layers`, `merged_train`); the error names the first override table
    (family, then agent) whose merge fails. The agent's own table was checked alone."""
    from tram.contract.agents import agent_kinds

    layers = train_layers(a, profile)
    kind = agent_kinds()[a.kind]

    def problem(n: int) -> str | None:  # why the merge of the first n layers fails, if it does
        train, env_steps = merged_train(layers[:n], profile)
        try:
            check_env_steps(env_steps, profile)
            kind.resolve(a.params, train)
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None

    if len(layers) == 1 or problem(len(layers)) is None:
        return
    for n in range(2, len(layers) + 1):
        exc = problem(n)
        if exc is not None:
            where = layers[n - 1][0]
            applied = "" if ".agent_train." in where else f", applied to agent '{a.name}'"
            raise ConfigError(f"{path}: '{where}'{applied}: {exc}")


def parse_experiments(data: dict[str, Any], path: Path) -> ExperimentsFile:
    """Validate a parsed TOML document; raise ConfigError on the first problem."""
    from tram.contract.agents import agent_kinds, validate_agent
    from tram.contract.envs import env_kinds, validate_scenario_params

    for key in data:
        if key not in TOP_LEVEL:
            raise ConfigError(
                f"{path}: unknown top-level table '{key}'", f"valid: {', '.join(TOP_LEVEL)}"
            )

    profiles: dict[str, ProfileSpec] = {}
    for name, table in data.get("profiles", {}).items():
        _check_table(
            path, f"profiles.{name}", table, {k: t for k, (t, _) in PROFILE_FIELDS.items()}
        )
        for k in ("eval_episodes", "eval_batch", "train_env_steps", "seed_group"):
            if k in table and table[k] <= 0:
                raise ConfigError(f"{path}: 'profiles.{name}.{k}' must be positive, got {table[k]}")
        for exp_name, n in table.get("experiment_max_seeds", {}).items():
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise ConfigError(
                    f"{path}: 'profiles.{name}.experiment_max_seeds.{exp_name}' must be a "
                    f"whole number >= 0, got {n!r}",
                    "0 runs every seed of that experiment, n the first n",
                )
        profiles[name] = ProfileSpec(name=name, **table)

    scenarios: dict[str, ScenarioSpec] = {}
    for name, table in data.get("scenarios", {}).items():
        _check_table(path, f"scenarios.{name}", table, SCENARIO_FIELDS, required=("env",))
        if table["env"] not in env_kinds():
            raise ConfigError(
                f"{path}: 'scenarios.{name}.env' is unknown env {table['env']!r}",
                f"valid: {', '.join(env_kinds())}",
            )
        try:
            validate_scenario_params(table["env"], table.get("params", {}))
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{path}: 'scenarios.{name}.params': {exc}") from None
        scenarios[name] = ScenarioSpec(
            name=name,
            env=table["env"],
            params=dict(table.get("params", {})),
            trained_on=table.get("trained_on"),
            description=table.get("description", ""),
            train_from=_parse_train_from(path, name, table.get("train_from", {}), "scenarios"),
        )
    for s in scenarios.values():
        if s.trained_on is not None and s.trained_on not in scenarios:
            raise ConfigError(
                f"{path}: 'scenarios.{s.name}.trained_on' names unknown scenario {s.trained_on!r}",
                f"valid: {', '.join(sorted(scenarios))}",
            )
        if s.trained_on is not None and scenarios[s.trained_on].env != s.env:
            raise ConfigError(
                f"{path}: 'scenarios.{s.name}.trained_on' names scenario "
                f"{s.trained_on!r} of env kind "
                f"'{scenarios[s.trained_on].env}', not '{s.env}'",
                "train on a scenario of the same env kind",
            )

    agents: dict[str, AgentSpec] = {}
    observes: dict[str, str] = {}  # agent name -> the observation variant it consumes
    for name, table in data.get("agents", {}).items():
        _check_table(path, f"agents.{name}", table, AGENT_FIELDS, required=("kind",))
        if table["kind"] not in agent_kinds():
            raise ConfigError(
                f"{path}: 'agents.{name}.kind' is unknown agent kind {table['kind']!r}",
                f"valid: {', '.join(agent_kinds())}",
            )
        try:
            resolved, _ = validate_agent(
                table["kind"], table.get("params", {}), table.get("train", {})
            )
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{path}: '{_refusing_table(name, table)}': {exc}") from None
        observes[name] = agent_kinds()[table["kind"]].observation(resolved)
        agents[name] = AgentSpec(
            name=name,
            kind=table["kind"],
            params=dict(table.get("params", {})),
            train=dict(table.get("train", {})),
            paper_label=table.get("paper_label"),
            weights_from=table.get("weights_from"),
            description=table.get("description", ""),
            train_from=_parse_train_from(path, name, table.get("train_from", {})),
        )
    for a in agents.values():
        _check_weights(path, a, agents)
    for a in agents.values():
        _check_train_from(path, a, agents, scenarios, observes)
    _check_train_from_cycles(path, agents)
    for sc in scenarios.values():
        if sc.train_from:
            where = f"scenarios.{sc.name}.train_from"
            _check_sources(path, where, sc.train_from, agents, scenarios, observes)

    from tram.contract.agents import train_families

    families = train_families()
    for prof in profiles.values():
        for family, table in prof.train.items():
            where = f"profiles.{prof.name}.train.{family}"
            if family not in families or not isinstance(table, dict):
                raise ConfigError(
                    f"{path}: '{where}' must be a table of overrides for the "
                    f"training family {family!r}",
                    f"write train = {{ <family> = {{ key = value }} }}; families: "
                    f"{', '.join(sorted(families))}",
                )
        for agent_name, table in prof.agent_train.items():
            where = f"profiles.{prof.name}.agent_train.{agent_name}"
            if agent_name not in agents:
                raise ConfigError(
                    f"{path}: '{where}' names unknown agent {agent_name!r}",
                    f"valid: {', '.join(sorted(agents))}",
                )
            if not isinstance(table, dict):
                raise ConfigError(f"{path}: '{where}' must be a table")
    for prof in profiles.values():
        for a in agents.values():
            _check_profile_train(path, a, prof)

    experiments: dict[str, ExperimentSpec] = {}
    for name, table in data.get("experiments", {}).items():
        where = f"experiments.{name}"
        # An experiment of includes only (`thesis`: every paper's grids) has no grid of its
        # own; one that names any of agents, scenarios and seeds needs all three.
        grid = ("agents", "scenarios", "seeds")
        own_grid = not table.get("include") or any(k in table for k in grid)
        _check_table(path, where, table, EXPERIMENT_FIELDS, required=grid if own_grid else ())
        if not own_grid:
            table = {**table, "agents": [], "scenarios": [], "seeds": []}
        _check_names(path, f"{where}.agents", table["agents"], agents, "agent")
        _check_names(path, f"{where}.scenarios", table["scenarios"], scenarios, "scenario")
        for agent_name in table["agents"]:
            for scen_name in table["scenarios"]:
                _check_pairing(
                    path, where, agents[agent_name], scenarios[scen_name], agents, observes
                )
        if own_grid and (
            not table["seeds"]
            or not all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in table["seeds"]
            )
        ):
            raise ConfigError(
                f"{path}: '{where}.seeds' must be a non-empty array of "
                f"non-negative integers, got {table['seeds']!r}"
            )
        repeated = sorted({s for s in table["seeds"] if table["seeds"].count(s) > 1})
        if repeated:  # a repeated seed would be one run, not the replicate it looks like
            raise ConfigError(
                f"{path}: '{where}.seeds' repeats {', '.join(map(str, repeated))}",
                "list each seed once",
            )
        profile = table.get("profile", "quick")
        if profile not in profiles:
            raise ConfigError(
                f"{path}: '{where}.profile' names unknown profile {profile!r}",
                f"valid: {', '.join(sorted(profiles))}",
            )
        thresholds = table.get("thresholds", {})
        for axis, values in thresholds.items():
            if (
                not isinstance(values, list)
                or not values
                or not all(
                    isinstance(v, (int, float, str)) and not isinstance(v, bool) for v in values
                )
            ):
                raise ConfigError(
                    f"{path}: '{where}.thresholds.{axis}' must be a non-empty "
                    f"array of numbers, got {values!r}"
                )
            known_axes = {
                ax for a in table["agents"] for ax in agent_kinds()[agents[a].kind].thresholds
            }
            if axis not in known_axes:
                raise ConfigError(
                    f"{path}: '{where}.thresholds.{axis}' is accepted by none of the "
                    f"experiment's agents",
                    f"their threshold axes: {', '.join(sorted(known_axes)) or '(none)'}",
                )
            _check_threshold_words(path, where, axis, values, [agents[a] for a in table["agents"]])
            _check_threshold_range(path, where, axis, values, [agents[a] for a in table["agents"]])
        experiments[name] = ExperimentSpec(
            name=name,
            agents=list(table["agents"]),
            scenarios=list(table["scenarios"]),
            seeds=list(table["seeds"]),
            profile=profile,
            thresholds={
                k: [x if isinstance(x, str) else float(x) for x in v] for k, v in thresholds.items()
            },
            description=table.get("description", ""),
            include=list(table.get("include", [])),
        )
    _check_includes(path, experiments)
    return ExperimentsFile(
        path=path, profiles=profiles, scenarios=scenarios, agents=agents, experiments=experiments
    )


def _check_includes(path: Path, experiments: dict[str, ExperimentSpec]) -> None:
    """An experiment's `include` names other known experiments, with no cycle."""
    for exp in experiments.values():
        for inc in exp.include:
            if not isinstance(inc, str) or inc not in experiments or inc == exp.name:
                raise ConfigError(
                    f"{path}: 'experiments.{exp.name}.include' names {inc!r}, not another "
                    "experiment",
                    f"valid: {', '.join(sorted(set(experiments) - {exp.name}))}",
                )

    def visit(name: str, trail: list[str]) -> None:
        for inc in experiments[name].include:
            if inc in trail:
                raise ConfigError(
                    f"{path}: 'experiments.{name}.include' makes a cycle: "
                    f"{' -> '.join([*trail[trail.index(inc) :], inc])}",
                    "an experiment cannot include itself, directly or through others",
                )
            visit(inc, [*trail, inc])

    for name in experiments:
        visit(name, [name])


def load_experiments(path: str | Path) -> ExperimentsFile:
    path = Path(path)
    if not path.exists():
        raise ConfigError(
            f"{path}: file not found", "run from the tram checkout or pass --experiments PATH"
        )
    if not path.is_file():
        raise ConfigError(f"{path}: is a folder, not a file", "pass --experiments the TOML file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:  # TOML is UTF-8 (TOML 1.0, "Spec")
        raise ConfigError(
            f"{path}: not UTF-8 text (byte {exc.start} is {exc.object[exc.start]:#04x})",
            "save the file as UTF-8",
        ) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}", "fix the syntax at that line") from None
    return parse_experiments(data, path)


def _check_threshold_range(path, where: str, axis: str, values: list, agents: list) -> None:
    """Numbers on a threshold axis lie in the range its agent kinds declare (qmdp_ie's
    zeta_threshold is a probability), so no evaluation of an impossible value is planned."""
    from tram.contract.agents import agent_kinds

    for a in agents:
        bad = agent_kinds()[a.kind].out_of_range(axis, values)
        if bad is not None:
            v, lo, hi = bad
            raise ConfigError(
                f"{path}: '{where}.thresholds.{axis}' value {v!r} is outside "
                f"[{lo:g}, {hi:g}], the range agent kind '{a.kind}' accepts",
                f"write values from {lo:g} to {hi:g}",
            )


def _check_threshold_words(path, where: str, axis: str, values: list, agents: list) -> None:
    """A word among a threshold axis's values (rpf's c_v_safe = "auto") must be one that an
    agent kind with that axis resolves at evaluation time (its `plan_thresholds`)."""
    from tram.contract.agents import agent_kinds

    words = [v for v in values if isinstance(v, str)]
    if not words:
        return
    kinds = [
        agent_kinds()[a.kind]
        for a in agents
        if axis in agent_kinds()[a.kind].thresholds and agent_kinds()[a.kind].plan_thresholds
    ]
    for word in words:
        problem = f"no agent kind with axis {axis!r} resolves words"
        for kind in kinds:
            try:
                kind.plan_thresholds({axis: word}, 1)
                break
            except ValueError as exc:
                problem = str(exc)
        else:
            raise ConfigError(
                f"{path}: '{where}.thresholds.{axis}' value {word!r}: {problem}",
                "write numbers (inf: no criterion), or 'auto' / 'auto:P' for c_v_safe",
            )
