"""Paper D's tables and figures, registered as D3, D4 (tables) and D5, D6, D8 (figures); the
calibration reports Dcal and Dbounds (`calibration`, `bounds`) register on import of this module.

Each is built from the evaluation runs of its experiment's plan (`paperD` for Tables 3-4 and
Figs. 6 and 8, `density` for Fig. 5), the thesis's values beside ours where the thesis has them.
"""

from __future__ import annotations

from pathlib import Path

from tram.errors import TramError
from tram.report.builders import figure_path, plan_table, scenario_of
from tram.report.paper_d.paper_values import PAPER_D_TABLE_3, PAPER_D_TABLE_4
from tram.report.registry import FigureReport, ReportContext, ReportSpec, register_report
from tram.report.tables import TableSpec

TABLE_3 = TableSpec(
    "3",
    "Paper D Table 3: result summary for the 4-car scenario",
    "paperD-4cars",
    PAPER_D_TABLE_3,
    training_time=True,
)
TABLE_4 = TableSpec(
    "4",
    "Paper D Table 4: results with an overtake agent (no retraining)",
    "paperD-overtake",
    PAPER_D_TABLE_4,
    training_time=False,
)


def _no_runs(ctx: ReportContext, agent: str, number: str) -> TramError:
    return TramError(
        f"no finished evaluation runs of agent {agent!r} in the plan of experiment "
        f"{ctx.experiment!r} (profile {ctx.profile}) for figure {number}",
        f"run `tram sweep {ctx.experiment}` first, or pass --agent / --experiment",
    )


def _output(ctx: ReportContext, number: str) -> Path:
    return figure_path(ctx, f"paperD-fig{number}")


def _fig5(ctx: ReportContext) -> FigureReport:
    from tram.report import figures as F
    from tram.report.paper_d import figures as PD

    agent = ctx.agent or "dqn"
    scenarios = {n: s for n, s in PD.DENSITY_SCENARIOS.items() if s in ctx.experiments.scenarios}
    df = PD.density_frame(
        ctx.store,
        agent,
        scenarios=scenarios,
        run_keys=ctx.eval_keys(agent=agent),
        profile_label=ctx.profile,
    )
    if df.empty:
        raise _no_runs(ctx, agent, "5")
    path = F.figure_outcomes(
        df,
        "n_cars",
        "cars on the crossing lane (per 50 m)",
        _output(ctx, "5"),
        f"{FIG_5.title}: {agent}",
        outcomes=ctx.env_kind(scenarios[min(scenarios)]).outcomes,
    )
    return FigureReport(path, df, "n_cars")


def _fig6(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_d import figures as PD

    path = PD.figure_episode(
        ctx.store,
        ctx.agent or "qmdp",
        _output(ctx, "6"),
        episode=ctx.episode,
        scenario=scenario_of(ctx, "paperD-4cars"),
        experiment=ctx.experiment,
    )
    return FigureReport(Path(path))


def _fig8(ctx: ReportContext) -> FigureReport:
    from tram.report import figures as F

    agent = ctx.agent or "qmdp-ie"
    scenario = scenario_of(ctx, "paperD-4cars")
    df = F.threshold_frame(
        ctx.store,
        agent,
        scenario=scenario,
        run_keys=ctx.eval_keys(scenario, agent),
        profile_label=ctx.profile,
    )
    if df.empty:
        raise _no_runs(ctx, agent, "8")
    path = F.figure_outcomes(
        df,
        "zeta_threshold",
        "zeta_threshold",
        _output(ctx, "8"),
        f"{FIG_8.title}: {agent}",
        outcomes=ctx.env_kind(scenario).outcomes,
    )
    return FigureReport(path, df, "zeta_threshold")


D3 = register_report(
    ReportSpec(
        "D", "3", "table", TABLE_3.title, "paperD", plan_table(TABLE_3), scenario=TABLE_3.scenario
    )
)
D4 = register_report(
    ReportSpec(
        "D", "4", "table", TABLE_4.title, "paperD", plan_table(TABLE_4), scenario=TABLE_4.scenario
    )
)
FIG_5 = register_report(
    ReportSpec(
        "D",
        "5",
        "figure",
        "Paper D Fig. 5: DQN without intention against traffic density (1-4 cars)",
        "density",
        _fig5,
        options={"--agent": "dqn"},
    )
)
FIG_6 = register_report(
    ReportSpec(
        "D",
        "6",
        "figure",
        "Paper D Fig. 6: one episode of a belief agent with the filter's intention bars",
        "paperD",
        _fig6,
        scenario="paperD-4cars",
        options={"--agent": "qmdp", "--episode": "0"},
    )
)
FIG_8 = register_report(
    ReportSpec(
        "D",
        "8",
        "figure",
        "Paper D Fig. 8: QMDP-IE outcomes against zeta_threshold (no retraining)",
        "paperD",
        _fig8,
        scenario="paperD-4cars",
        options={"--agent": "qmdp-ie"},
    )
)

# Issue 9's calibration reports (Dcal: candidate rule sets against the thesis; Dbounds: their
# foresight bounds) register themselves.
from tram.report.paper_d import bounds, calibration  # noqa: E402,F401
