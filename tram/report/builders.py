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


def check_scenario(ctx: ReportContext) -> None:
    """A `--scenario` that the plan's experiments do not know is a one-line error naming the
    valid ones (reports that take every scenario of their runs)."""
    if ctx.scenario is not None:
        scenario_of(ctx, ctx.scenario)


def no_runs(ctx: ReportContext, what: str, report: str) -> TramError:
    """The one-line error of a report whose runs are not in the plan yet, with the sweep that
    makes them."""
    return TramError(
        f"no {what} in the plan of experiment {ctx.experiment!r} (profile {ctx.profile}) "
        f"for {report}",
        f"run `tram sweep {ctx.experiment} --profile {ctx.profile}` first, or pass --experiment",
    )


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
