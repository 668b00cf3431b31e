"""Paper B's results, registered as B1 (Table 1), B6 and B7 (Figs. 6-7) and Bconv (the
episodes to converge, §6), all from the runs of the `paperB` experiment's plan (or
`--experiment`'s).

    B1     Table 1: success rate and collision-to-timeout ratio (CTR) per controller (SM, MPC)
           on the single and the double crossing (pooled over the plan's d_cross values, then
           one row per d_cross), final evaluations, Wilson 95 % intervals, sd over seeds,
           the mean count of infeasible plans per episode, the paper's values beside them
    B6     Fig. 6: success rate over training, single crossing, SM vs MPC (mean ±sd over seeds)
    B7     Fig. 7: the CTR over training, the same runs
    Bconv  episodes to converge per controller on the single crossing by the rule of
           tram.report.paper_b.data (smoothed success within 2 points of its final value),
           beside §6's 1e4 (MPC) and 4e4 (SM)
"""

from __future__ import annotations

from tram.report.builders import check_scenario, figure_path, no_runs
from tram.report.paper_b import data as D
from tram.report.registry import FigureReport, ReportContext, ReportSpec, register_report
from tram.report.tables import FrameTable

EXPERIMENT = "paperB"


TABLE_1_NOTES = (
    "per controller and crossing: value, lo-hi its Wilson 95 % interval over the pooled "
    "episodes (the CTR over their failures), sd the sd over seeds, n the episodes it is over",
    "success %: successes over episodes; CTR %: collisions over failures (collisions and "
    "timeouts; Paper B §6: 0 all failures timeouts, 1 all collisions); infeasible / "
    "episode: solves of B.5 that were infeasible (p_crash = 1; 0 for SM, which has no plan)",
    "double: every d_cross of the plan pooled (Table 1 gives one number), then each d_cross",
    "paper: value: Paper B Table 1 (thesis Table 6.1); the thesis names its CTR column "
    "'Timeout Ratio'",
)


def _table1(ctx: ReportContext) -> FrameTable:
    check_scenario(ctx)
    frame = D.table1_frame(ctx)
    if frame.empty:
        raise no_runs(ctx, "evaluations on Paper B's env kind (stg_b)", "table 1")
    return FrameTable(title=TABLE_1.title, frame=frame, notes=TABLE_1_NOTES)


def _convergence(ctx: ReportContext) -> FrameTable:
    check_scenario(ctx)
    frame = D.convergence_frame(ctx, "single")
    if frame.empty:
        raise no_runs(ctx, "finished trainings on the single crossing", "table conv")
    return FrameTable(
        title=CONVERGE.title,
        frame=frame,
        notes=(
            f"rule: the success rate of each greedy evaluation, smoothed by a trailing mean of "
            f"{D.WINDOW} evaluations; a training has converged at the first evaluation from "
            f"which the smoothed rate stays within {100 * D.TOLERANCE:g} points of its final "
            f"value (the mean of its last {D.WINDOW}); episodes: the training episodes then, "
            "mean and sd over seeds",
            "a training that is still improving at its end converges, by this rule, near its "
            "end: compare against the budget (the plan's env steps)",
            "paper: value: §6, 'the MPC agent converges after 10^4 training episodes, while "
            "the previous SM agent converges after 4 10^4' (no rule stated)",
        ),
    )


def _figure(number: str, metric: str, ylabel: str):
    def build(ctx: ReportContext) -> FigureReport:
        from tram.report.paper_b.figures import figure_curve

        check_scenario(ctx)
        _wide, df = D.curves(ctx, "single")
        if df.empty:
            raise no_runs(ctx, "finished trainings on the single crossing", f"figure {number}")
        spec = FIGURES[number]
        path = figure_curve(df, metric, ylabel, spec.title, figure_path(ctx, f"paperB-fig{number}"))
        shown = (
            "controller",
            "scenario",
            "seeds",
            "train_episodes_mean",
            f"{metric}_mean",
            f"{metric}_sd",
        )
        return FigureReport(path, df, "step", shown=shown)

    return build


FIGURES: dict[str, ReportSpec] = {}
for _number, _metric, _ylabel, _title in (
    (
        "6",
        "success_rate",
        "success rate %",
        "Paper B Fig. 6: success rate over training, single crossing, MPC vs SM",
    ),
    (
        "7",
        "ctr",
        "collision to timeout ratio (CTR) %",
        "Paper B Fig. 7: CTR over training, single crossing, MPC vs SM",
    ),
):
    FIGURES[_number] = register_report(
        ReportSpec(
            paper="B",
            number=_number,
            kind="figure",
            title=_title,
            experiment=EXPERIMENT,
            build=_figure(_number, _metric, _ylabel),
        )
    )

TABLE_1 = register_report(
    ReportSpec(
        paper="B",
        number="1",
        kind="table",
        title="Paper B Table 1: success rate and CTR, SM and MPC, single and double crossing",
        experiment=EXPERIMENT,
        build=_table1,
    )
)

CONVERGE = register_report(
    ReportSpec(
        paper="B",
        number="conv",
        kind="table",
        title="Paper B §6: training episodes to converge, single crossing, SM and MPC",
        experiment=EXPERIMENT,
        build=_convergence,
    )
)
