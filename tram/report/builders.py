"""What every paper's report builders share (`tram.report.registry.ReportSpec.build`).

A builder gets a `ReportContext`; these read it the same way for every paper: the scenario a
report reads (`--scenario`, else the report's own, checked against experiments.toml), the file
a figure is written to (`--output`, else results/figures/<stem>.png) and a thesis table from
the runs of the experiment's plan.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from tram.errors import TramError
from tram.report.registry import ReportContext
from tram.report.tables import OutcomeTable, TableSpec, build_outcome_table


def scenario_of(ctx: ReportContext, default: str) -> str:
    """`--scenario` or the report's own `default`; one line naming the valid where unknown."""
    scenario = ctx.scenario or default
    if scenario not in ctx.experiments.scenarios:
        raise TramError(
            f"unknown scenario {scenario!r}",
            f"valid: {', '.join(sorted(ctx.experiments.scenarios))}",
        )
    return scenario


def figure_path(ctx: ReportContext, stem: str) -> Path:
    """`--output`, else results/figures/<stem>.png (e.g. stem paperD-fig5)."""
    return ctx.output or Path("results") / "figures" / f"{stem}.png"


def plan_table(spec: TableSpec) -> Callable[[ReportContext], OutcomeTable]:
    """The builder of a thesis table: the finished evaluation runs of the plan on the spec's
    scenario (or `--scenario`), the thesis's rows beside them by the agents' paper labels."""

    def build(ctx: ReportContext) -> OutcomeTable:
        scenario = scenario_of(ctx, spec.scenario)
        return build_outcome_table(
            ctx.store,
            spec,
            scenario=scenario,
            profile=ctx.profile,
            paper_labels=ctx.paper_labels,
            run_keys=ctx.eval_keys(scenario),
            outcomes=ctx.env_kind(scenario).outcomes,
            experiment=ctx.experiment,
        )

    return build
