"""Plan evaluations at evaluation-time env overrides (`tram eval --ood-speed 20`).

Paper C §4.2 (Fig. 7) tests the trained agents with every surrounding vehicle's desired speed
fixed at one value in [10, 20] m/s, outside the training distribution. Here that is any
`EvalOverride` an env kind declares (`ood_speed` for Papers C and D): the experiment's own
evaluation jobs, planned by `tram.runner.plan.plan` (same agents, seeds, episodes, weights),
each repeated for every override value with `"eval_overrides": {name: value}` in its config.
The override is applied by the worker through the env kind (`run_eval`), so the key, hence
the stored result, changes with it and a second identical call recomputes nothing.

The training runs are the experiment's own (same keys as `tram sweep`'s): evaluation never
trains; `missing_trainings` tells the caller which checkpoints are not there yet.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from tram.config.experiments import ExperimentsFile
from tram.contract.agents import agent_kinds
from tram.contract.envs import env_kinds
from tram.errors import TramError
from tram.runner.plan import Job, config_key, plan

#: More values than this in one option is a typo (e.g. a step of 0.001), not an experiment.
MAX_VALUES = 200

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def _number(text: str, option: str, inf: bool = False) -> float:
    if inf and text.strip().lower() in ("inf", "+inf"):
        return math.inf  # a threshold that never binds (c_v_safe = inf: no criterion)
    if not _NUMBER.match(text.strip()):
        raise TramError(
            f"{option}: {text.strip()!r} is not a number",
            "write a value (20), a list (10,15,20) or a range lo:hi[:step] "
            "(10:20:2)" + (", or inf" if inf else ""),
        )
    return float(text)


def parse_values(text: str, option: str = "value", inf: bool = False) -> tuple[float, ...]:
    """`20` -> (20,); `10,15,20` -> a list; `lo:hi[:step]` -> lo, lo+step, ... up to and
    including hi (when hi is a whole number of steps from lo; step defaults to 1). With `inf`,
    a single value may be `inf` (thresholds)."""
    out: list[float] = []
    for part in text.split(","):
        if ":" not in part:
            out.append(_number(part, option, inf))
            continue
        bits = part.split(":")
        if len(bits) not in (2, 3):
            raise TramError(
                f"{option}: range {part.strip()!r} must be lo:hi or lo:hi:step",
                "e.g. 10:20:2 for 10, 12, ..., 20",
            )
        lo, hi = _number(bits[0], option), _number(bits[1], option)
        step = _number(bits[2], option) if len(bits) == 3 else 1.0
        if step <= 0 or hi < lo:
            raise TramError(
                f"{option}: range {part.strip()!r} is empty",
                "write lo:hi:step with lo <= hi and step > 0",
            )
        n = math.floor((hi - lo) / step + 1e-9) + 1  # inclusive end, robust to 0.1-like steps
        if n > MAX_VALUES:
            raise TramError(
                f"{option}: range {part.strip()!r} has {n} values",
                f"use a larger step (at most {MAX_VALUES} values)",
            )
        # Rounded so 10:11:0.1 gives 10.3, not 10.299999999999999: values enter run keys.
        out += [round(lo + i * step, 9) for i in range(n)]
    if len(out) > MAX_VALUES:
        raise TramError(f"{option}: {len(out)} values", f"at most {MAX_VALUES}")
    return tuple(dict.fromkeys(out))  # in order, each once


def parse_thresholds(text: str, option: str = "value") -> tuple[float | str, ...]:
    """As `parse_values` with inf, where a part may also be a word that an agent kind resolves
    when the evaluation runs (its `plan_thresholds`; checked by `plan_eval`): rpf's `auto` or
    `auto:P` (c_v_safe from the P-th percentile of in-distribution c_v), e.g. `0.2,inf,auto`."""
    out: list[float | str] = []
    for part in text.split(","):
        word = part.strip().lower()
        if word[:1].isalpha() and word not in ("inf", "+inf"):
            out.append(word)
        else:
            out += parse_values(part, option, inf=True)
    return tuple(dict.fromkeys(out))


def parse_assignment(text: str, option: str, inf: bool = False) -> tuple[str, tuple[float, ...]]:
    """`name=values` (values as `parse_values`), e.g. `zeta_threshold=0.5,0.9`."""
    name, sep, values = text.partition("=")
    if not sep or not name.strip():
        raise TramError(
            f"{option}: {text!r} is not NAME=VALUES", f"e.g. {option} zeta_threshold=0.5,0.9"
        )
    return name.strip(), parse_values(values, f"{option} {name.strip()}", inf)


@dataclass(frozen=True)
class EvalRequest:
    """What `tram eval` asks for; empty fields mean the experiment's own."""

    experiment: str
    profile: str | None = None
    #: override name -> values, an axis each (all combinations are evaluated)
    overrides: Mapping[str, Sequence[float]] = field(default_factory=dict)
    agents: Sequence[str] = ()
    scenarios: Sequence[str] = ()
    #: threshold axis -> values (numbers, or "auto[:P]" for c_v_safe); replaces the
    #: experiment's values of that axis
    thresholds: Mapping[str, Sequence[float | str]] = field(default_factory=dict)
    episodes: int | None = None


@dataclass
class EvalPlan:
    experiment: str
    profile: str
    eval_batch: int
    jobs: list[Job]  # eval jobs only
    #: the experiment's train jobs these evaluations load (key -> job)
    trainings: dict[str, Job]
    override_names: tuple[str, ...]
    units: dict[str, str] = field(default_factory=dict)  # override name -> unit ("m/s")
    #: in-distribution counterparts (same config without eval_overrides) of the jobs whose
    #: agent kind stores detector scores (`AgentKind.stores_scores`; rpf without the
    #: criterion): run too, not shown, the AUROC's negatives
    references: list[Job] = field(default_factory=list)

    def missing_trainings(self, statuses: Mapping[str, str]) -> list[Job]:
        """The trainings that are not done, given `store.statuses(...)` of their keys."""
        return [j for k, j in self.trainings.items() if statuses.get(k) != "done"]


def _check_names(what: str, asked: Sequence[str], valid: Sequence[str], experiment: str) -> None:
    unknown = [a for a in asked if a not in valid]
    if unknown:
        raise TramError(
            f"unknown {what} {', '.join(map(repr, unknown))} in experiment '{experiment}'",
            f"valid: {', '.join(valid)}",
        )


def plan_eval(file: ExperimentsFile, request: EvalRequest) -> EvalPlan:
    """The evaluation jobs of `request` (TramError on bad input, before any database use)."""
    exp = file.experiment(request.experiment)
    prof = file.profile(request.profile or exp.profile)
    agents = list(request.agents) or exp.agents
    scenarios = list(request.scenarios) or exp.scenarios
    _check_names("agent", agents, exp.agents, exp.name)
    _check_names("scenario", scenarios, exp.scenarios, exp.name)
    axes = {ax for a in agents for ax in agent_kinds()[file.agents[a].kind].thresholds}
    for axis, values in request.thresholds.items():
        if axis not in axes:
            raise TramError(
                f"threshold axis '{axis}' is accepted by none of the agents {', '.join(agents)}",
                f"their axes: {', '.join(sorted(axes)) or 'none'}",
            )
        if not values:
            raise TramError(f"threshold axis '{axis}' has no values")
        for word in (v for v in values if isinstance(v, str)):
            _check_word(file, agents, axis, word)
        _check_range(file, agents, axis, values)
    if request.episodes is not None and request.episodes <= 0:
        raise TramError(f"--episodes must be positive, got {request.episodes}")
    for name, values in request.overrides.items():
        if not values:
            raise TramError(f"override '{name}' has no values")
        for s in scenarios:
            _check_override(file, s, name, values)
    for s in scenarios:  # combinations too: an env may refuse two overrides together
        for combo in _combinations(request.overrides):
            _check_override_combo(file, s, combo)

    # The experiment's plan, narrowed to the request: same keys for the training runs.
    narrowed = dataclasses.replace(
        exp,
        agents=agents,
        scenarios=scenarios,
        thresholds={
            **exp.thresholds,
            **{
                k: [v if isinstance(v, str) else float(v) for v in vs]
                for k, vs in request.thresholds.items()
            },
        },
    )
    profile = dataclasses.replace(prof, eval_episodes=request.episodes or prof.eval_episodes)
    view = dataclasses.replace(
        file,
        experiments={**file.experiments, exp.name: narrowed},
        profiles={**file.profiles, prof.name: profile},
    )
    base = plan(view, exp.name, prof.name)
    trainings = {j.key: j for j in base if j.kind == "train"}
    jobs: dict[str, Job] = {}
    references: dict[str, Job] = {}
    for j in (j for j in base if j.kind == "eval"):
        scores = agent_kinds()[j.agent_kind].stores_scores
        if request.overrides and scores is not None and scores(j.thresholds):
            references[j.key] = j
        for combo in _combinations(request.overrides):
            config = dict(j.config)
            if combo:
                config["eval_overrides"] = {**config.get("eval_overrides", {}), **combo}
            job = dataclasses.replace(j, key=config_key(config), config=config)
            jobs.setdefault(job.key, job)
    return EvalPlan(
        experiment=exp.name,
        profile=prof.name,
        eval_batch=prof.eval_batch,
        jobs=list(jobs.values()),
        trainings=trainings,
        override_names=tuple(request.overrides),
        references=[j for k, j in references.items() if k not in jobs],
        units={
            n: env_kinds()[file.scenarios[scenarios[0]].env].eval_overrides[n].unit
            for n in request.overrides
        },
    )


def _check_range(file: ExperimentsFile, agents: Sequence[str], axis: str, values: list) -> None:
    """As experiments.toml's thresholds: a number outside the range an agent kind declares for
    the axis (qmdp_ie's zeta_threshold is a probability) is refused before anything runs."""
    for a in agents:
        kind = agent_kinds()[file.agents[a].kind]
        bad = kind.out_of_range(axis, values)
        if bad is not None:
            v, lo, hi = bad
            raise TramError(
                f"threshold {axis} = {v:g} is outside [{lo:g}, {hi:g}], the range agent "
                f"'{a}' (kind {kind.name}) accepts",
                f"give {axis} values from {lo:g} to {hi:g}",
            )


def _check_word(file: ExperimentsFile, agents: Sequence[str], axis: str, word: str) -> None:
    problem = f"no agent with axis '{axis}' resolves words"
    for a in agents:
        kind = agent_kinds()[file.agents[a].kind]
        if axis in kind.thresholds and kind.plan_thresholds is not None:
            try:
                kind.plan_thresholds({axis: word}, 1)
                return
            except ValueError as exc:
                problem = str(exc)
    raise TramError(f"threshold {axis} = {word!r}: {problem}", "write auto or auto:P, or numbers")


def _combinations(overrides: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    names = list(overrides)
    return [
        dict(zip(names, map(float, values)))
        for values in itertools.product(*(overrides[n] for n in names))
    ]


def _check_override(
    file: ExperimentsFile, scenario: str, name: str, values: Sequence[float]
) -> None:
    s = file.scenarios[scenario]
    kind = env_kinds()[s.env]
    if name not in kind.eval_overrides:
        having = [k for k, v in env_kinds().items() if name in v.eval_overrides]
        raise TramError(
            f"env kind '{s.env}' of scenario '{scenario}' accepts no evaluation override '{name}'",
            f"env kinds that do: {', '.join(having) or 'none'}; its overrides: "
            f"{', '.join(kind.eval_overrides) or 'none'}",
        )
    params = kind.resolve(s.params)
    for v in values:
        try:
            kind.eval_overrides[name](params, v)
        except ValueError as exc:
            raise TramError(
                f"{name} {v:g} for scenario '{scenario}' (env kind '{s.env}'): {exc}",
                f"pick values in [{kind.eval_overrides[name].lo:g}, "
                f"{kind.eval_overrides[name].hi:g}]",
            ) from None


def _check_override_combo(file: ExperimentsFile, scenario: str, combo: dict[str, float]) -> None:
    s = file.scenarios[scenario]
    kind = env_kinds()[s.env]
    try:
        kind.apply_overrides(kind.resolve(s.params), combo)
    except (ValueError, TypeError) as exc:
        shown = ", ".join(f"{k}={v:g}" for k, v in combo.items())
        raise TramError(
            f"scenario '{scenario}' (env kind '{s.env}') refuses {shown}: {exc}",
            "pick other override values",
        ) from None
