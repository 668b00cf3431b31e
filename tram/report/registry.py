"""Every table and figure tram can regenerate, keyed per paper: `D3` is Paper D's Table 3.

A `ReportSpec` names its paper, number and kind (table | figure), the experiment that defines
it (the default of `tram report --experiment`) and a builder. The builder gets a
`ReportContext` whose `eval_keys` are the evaluation runs of that experiment's plan under the
chosen profile: a report never pools runs of an older config of the same agent name, because
their keys are not in the plan. A paper adds its reports with `register_report(...)` calls in a
module its plug-in names in `report_modules` (tram.contract.plugins); the CLI finds them by
`--paper X --table N` / `--figure N`. A table's builder returns outcome rates (an
`OutcomeTable`) or any other numbers with a title and notes (a `FrameTable`, e.g. mean return
or regret with its spread over seeds); both render in every format.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from tram.contract import plugins
from tram.errors import TramError

KINDS = ("table", "figure")


@dataclass
class ReportContext:
    """What a builder may use: the database, the experiment's plan and the user's options."""

    store: Any
    experiments: Any  # tram.config.ExperimentsFile
    experiment: str
    profile: str
    jobs: list  # tram.runner.plan.Job of the experiment's plan under `profile`
    scenario: str | None = None  # --scenario, overriding the report's own
    agent: str | None = None
    episode: int = 0
    output: Path | None = None

    def eval_keys(self, scenario: str | None = None, agent: str | None = None) -> set[str]:
        return {
            j.key
            for j in self.jobs
            if j.kind == "eval"
            and (scenario is None or j.scenario == scenario)
            and (agent is None or j.agent == agent)
        }

    @property
    def paper_labels(self) -> dict[str, str]:
        """Agent name -> the thesis's row label, from experiments.toml."""
        return {a.name: a.paper_label for a in self.experiments.agents.values() if a.paper_label}

    def env_kind(self, scenario: str):
        from tram.contract.envs import env_kinds

        return env_kinds()[self.experiments.scenarios[scenario].env]


@dataclass
class FigureReport:
    """A figure written to `path`, with the numbers behind it (None for illustrations)."""

    path: Path
    frame: pd.DataFrame | None = None
    x: str | None = None  # the frame's x column, shown first
    #: the columns the terminal shows after x (default: outcome shares and success time)
    shown: tuple[str, ...] = ()


@dataclass(frozen=True)
class ReportSpec:
    paper: str  # "D"
    number: str  # "3"
    kind: str  # "table" | "figure"
    title: str
    experiment: str  # the experiment that defines it: default of --experiment
    #: -> OutcomeTable or FrameTable (tables: tram.report.tables) | FigureReport (figures)
    build: Callable[[ReportContext], Any]
    scenario: str | None = None  # its scenario, where it has one
    options: dict[str, str] = field(default_factory=dict)  # extra CLI options it reads

    @property
    def id(self) -> str:
        return f"{self.paper}{self.number}"


REPORTS: dict[str, ReportSpec] = {}


def register_report(spec: ReportSpec) -> ReportSpec:
    if spec.kind not in KINDS:
        raise ValueError(f"report kind must be one of {KINDS}, got {spec.kind!r}")
    key = f"{spec.kind}:{spec.id}"
    if key in REPORTS and REPORTS[key] is not spec:
        raise ValueError(f"{spec.kind} {spec.id} is already registered")
    REPORTS[key] = spec
    return spec


def reports() -> list[ReportSpec]:
    """Every registered report, grouped by paper, tables before figures, by number."""
    plugins.load("report")

    def order(r: ReportSpec):
        num = int(r.number) if r.number.isdigit() else 10**6
        return (r.paper, KINDS.index(r.kind), num, r.number)

    return sorted(REPORTS.values(), key=order)


def find_report(paper: str, kind: str, number: str) -> ReportSpec:
    """`--paper D --table 3` (or `--table D3`) -> its spec; a one-line error names the valid."""
    number = str(number)
    if number[:1].isupper():  # an id such as D3 names the paper itself (Dcal: D's "cal")
        paper, number = number[:1], number[1:]
    paper = paper.upper()
    for r in reports():
        if (r.paper, r.kind, r.number) == (paper, kind, number):
            return r
    valid = [r.number for r in reports() if r.paper == paper and r.kind == kind]
    papers = sorted({r.paper for r in reports()})
    if paper not in papers:
        raise TramError(f"no reports of paper {paper!r}", f"papers: {', '.join(papers)}")
    raise TramError(
        f"unknown {kind} {number!r} of paper {paper}",
        f"valid: {', '.join(valid) or 'none'}; see `tram report --list`",
    )
