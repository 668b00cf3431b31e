"""Paper E's figures and tables, registered as E2-E4 (figures) and E1-E2 (tables).

    E2 (figure)  cumulative reward over env steps, mean ± SE over the 10 novel tasks: Chain,
                 dm_LQR_2_1, dm_LQR_6_2 (columns) x realisable / non-realisable (rows);
                 MLEMTRL, Meta-MLEMTRL, PSRL (§8, Fig. 2)
    E3 (figure)  CartPole: MLEMTRL's final regret against KL(target || best proxy), log-log,
                 non-zero regret only, a least-squares line in log-log (the thesis: a GP)
    E4 (figure)  Meta-MLEMTRL's prior p in {0, 0.25, 0.5, 0.75, 1} on Chain (Fig. 4)
    E1 (table)   transfer improvements over PSRL: jumpstart, asymptotic, learning speed and
                 final regret, each by one stated rule (the thesis states them qualitatively)
    E2 (table)   beyond the paper: realisability gap, estimation error, total deviation, KL
                 to the best proxy, share in the hull, and Chain's E.9 bound against the
                 value gap

All are built from the training runs of the `paperE` experiment's plan (or `--experiment`'s),
which includes the ablation's runs; the source fits never enter them.
"""

from __future__ import annotations

from pathlib import Path

from tram.errors import TramError
from tram.report.builders import figure_path, no_runs
from tram.report.paper_e import data as D
from tram.report.registry import FigureReport, ReportContext, ReportSpec, register_report
from tram.report.tables import FrameTable

EXPERIMENT = "paperE"
FIG_2_ENVS = ("chain", "lqr21", "lqr62")


def _output(ctx: ReportContext, number: str) -> Path:
    return figure_path(ctx, f"paperE-fig{number}")


def _label(ctx: ReportContext, agent: str) -> str:
    return ctx.paper_labels.get(agent, agent)


# --- Fig. 2 ------------------------------------------------------------------------------


def _fig2(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_e.figures import figure_rewards

    jobs = D.learner_jobs(ctx.jobs, D.LEARNERS, FIG_2_ENVS)
    curves = D.curve_frame(ctx.store, jobs)
    if curves.empty:
        raise no_runs(ctx, "finished MLEMTRL, Meta-MLEMTRL or PSRL runs", "figure 2")
    df = D.ordered(D.mean_curves(curves), D.LEARNERS, then=("step",))
    envs = [D.ENVS[e] for e in FIG_2_ENVS]
    path = figure_rewards(df, _output(ctx, "2"), FIG_2.title, envs, D.LEARNERS, ctx.paper_labels)
    return FigureReport(path, df, "step", shown=("env", "setting", "agent", "mean", "se", "n"))


# --- Fig. 3 ------------------------------------------------------------------------------


def _fig3(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_e.figures import figure_regret_kl

    agent = ctx.agent or D.MLEMTRL
    if agent == D.PSRL:
        raise TramError(
            "figure 3: PSRL uses no source models, so it has no KL to a best proxy",
            "pass --agent mlemtrl or meta-mlemtrl",
        )
    jobs = D.learner_jobs(ctx.jobs, [agent], ["cartpole"])
    summaries = D.run_summaries(ctx.store, jobs)
    if not summaries:
        raise no_runs(ctx, f"finished CartPole runs of {agent!r}", "figure 3")
    df = D.regret_kl_frame(summaries, jobs)
    shown = df[df["shown"]]
    slope, intercept = D.loglog_fit(shown["kl"], shown["regret"])
    df.attrs.update(slope=slope, intercept=intercept)
    path = figure_regret_kl(
        df, _output(ctx, "3"), FIG_3.title, slope, intercept, _label(ctx, agent)
    )
    return FigureReport(path, df, "seed", shown=("setting", "kl", "regret", "shown"))


# --- Fig. 4 ------------------------------------------------------------------------------


def _fig4(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_e.figures import figure_ablation

    jobs = {
        k: j
        for k, j in D.learner_jobs(ctx.jobs, None, ["chain"]).items()
        if j.agent_kind in ("mlemtrl", "meta_mlemtrl")
    }
    curves = D.curve_frame(ctx.store, jobs)
    if curves.empty:
        raise no_runs(ctx, "finished Meta-MLEMTRL or MLEMTRL runs on Chain", "figure 4")
    curves["p"] = curves["key"].map(lambda k: D.prior_p(jobs[k]))
    df = D.over_tasks(curves, ["setting", "p", "agent", "step"], "cumulative_reward")
    df = D.ordered(df, then=("p", "step"))
    path = figure_ablation(df, _output(ctx, "4"), FIG_4.title)
    return FigureReport(path, df, "step", shown=("setting", "p", "mean", "se", "n"))


# --- Table 1 -----------------------------------------------------------------------------


def _table1(ctx: ReportContext) -> FrameTable:
    jobs = D.learner_jobs(ctx.jobs, D.LEARNERS)
    curves = D.curve_frame(ctx.store, jobs)
    frame = D.transfer_table(D.per_task_quantities(curves)) if not curves.empty else curves
    if not frame.empty:
        frame["agent"] = frame["agent"].map(lambda a: _label(ctx, a))
    steps = sorted({int(s) for s in D.final_values(curves)["step"]}) if len(curves) else []
    return FrameTable(
        title=TABLE_1.title,
        frame=frame,
        notes=(
            "per column x: the mean over tasks (seeds), x_se its standard error sd/sqrt(n); "
            "regret: cumulative regret at the last step over the agent's tasks; x_diff: "
            "agent minus PSRL on the same task, over the pairs",
            *D.TRANSFER_RULES,
            f"T (steps per task) in these runs: {', '.join(map(str, steps)) or '—'}; rewards "
            "per step in each env's own units",
            "the thesis states these improvements only qualitatively (§8, Figs. 2 and 4): it "
            "gives no numbers, so this table has no paper column",
        ),
    )


# --- Table 2 -----------------------------------------------------------------------------

TABLE_2_NOTES = (
    "per column x: the mean over tasks (seeds), x_se its standard error sd/sqrt(n)",
    "gap: the LP's L1 distance of the true target's model from the hull of the true source "
    "models (summary target.realisability_gap; 0: realisable); gap_fitted: from the hull of "
    "the fitted source models (realisability_gap_fitted)",
    "estimation_error: L1 between the final MLE mixture and the best proxy in the hull "
    "(estimation_error_l1); total_deviation: L1 between the final model and the true target "
    "(total_deviation_l1, §6)",
    "kl_best_proxy: mean KL(target || best proxy) per transition under the run's visitation",
    "in_hull: share of the targets the LP found inside the true sources' hull",
    "E.9 (Chain only): value_gap = max_s |V*(s) - V^pi(s)| of the final policy and e9_bound = "
    "3 (eps_estim + eps_realise) / (1 - gamma)^2 x r_max, means over tasks; e9_held of "
    "e9_runs: runs where value_gap <= e9_bound",
    "the thesis has no such table",
)


def _table2(ctx: ReportContext) -> FrameTable:
    jobs = D.learner_jobs(ctx.jobs, D.TRANSFER)
    per_run = D.diagnostics_per_run(D.run_summaries(ctx.store, jobs), jobs)
    frame = D.diagnostics_table(per_run)
    if not frame.empty:
        frame["agent"] = frame["agent"].map(lambda a: _label(ctx, a))
    return FrameTable(title=TABLE_2.title, frame=frame, notes=TABLE_2_NOTES)


FIG_2 = register_report(
    ReportSpec(
        paper="E",
        number="2",
        kind="figure",
        title="Paper E Fig. 2: cumulative reward over env steps, MLEMTRL, Meta-MLEMTRL, PSRL",
        experiment=EXPERIMENT,
        build=_fig2,
    )
)
FIG_3 = register_report(
    ReportSpec(
        paper="E",
        number="3",
        kind="figure",
        title="Paper E Fig. 3: CartPole regret vs KL to the best proxy (log-log)",
        experiment=EXPERIMENT,
        build=_fig3,
        options={"--agent": D.MLEMTRL},
    )
)
FIG_4 = register_report(
    ReportSpec(
        paper="E",
        number="4",
        kind="figure",
        title="Paper E Fig. 4: Meta-MLEMTRL's prior p on Chain",
        experiment=EXPERIMENT,
        build=_fig4,
    )
)
TABLE_1 = register_report(
    ReportSpec(
        paper="E",
        number="1",
        kind="table",
        title="Paper E: transfer improvements of MLEMTRL and Meta-MLEMTRL over PSRL",
        experiment=EXPERIMENT,
        build=_table1,
    )
)
TABLE_2 = register_report(
    ReportSpec(
        paper="E",
        number="2",
        kind="table",
        title="Paper E beyond the paper: realisability and estimation",
        experiment=EXPERIMENT,
        build=_table2,
    )
)
