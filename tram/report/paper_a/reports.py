"""Paper A's results table and figures, registered as A1 (table) and A4-A7 (figures).

    A1  per scenario and agent: success, collision and timeout rates of the final evaluation
        (Wilson 95 % intervals over its episodes, sd over seeds), CTR (collisions / failures),
        mean episodic return, the best evaluation of each training's learning curve (success,
        CTR, return: the thesis's "best policy"), and the thesis's values in `paper: ...`
        columns (§7; the thesis has no such table)
    A4  Fig. 4: success rate and CTR over training, DRQN with and without experience replay
    A5  Fig. 5: the same, DRQN with and without dropout
    A6  Fig. 6: success and collision rates over training, DRQN vs DQN on mixed-intention
        traffic (every scenario's cars take way, give way or drive cautiously)
    A7  Fig. 7: success rate over training, DRQN with shared per-car weights vs fully connected

The figures are the training runs' learning curves (greedy evaluations every `eval_every` env
steps on `eval_episodes` fixed episodes, §7's "every 300 episodes ... over 300 evaluation
episodes"), mean ±sd over seeds against the mean count of training episodes, one column per
scenario of the plan (single and double crossing; `--scenario` for one). Figs. 4, 5 and 7
ablate the DRQN (§7: Fig. 4's red curve has "all methods included", Fig. 7's baseline is "a
fully connected DRQN"). All are built from the runs of the `paperA` experiment's plan (or
`--experiment`'s), which includes the Q-masking variant's.
"""

from __future__ import annotations

from tram.report.builders import check_scenario, figure_path, no_runs
from tram.report.paper_a import data as D
from tram.report.registry import FigureReport, ReportContext, ReportSpec, register_report
from tram.report.tables import FrameTable

EXPERIMENT = "paperA"
DRQN, DQN = "drqn-a", "dqn-a"
NO_REPLAY, NO_DROPOUT, FULLY_CONNECTED = "drqn-a-noreplay", "drqn-a-nodropout", "drqn-a-fc"


def _schedule(ctx: ReportContext) -> str:
    """The plan's evaluation schedules during training, from its resolved train tables."""
    got = sorted(
        {
            (
                j.config["agent"]["train"].get("eval_every"),
                j.config["agent"]["train"].get("eval_episodes"),
            )
            for j in ctx.jobs
            if j.kind == "train" and "eval_every" in j.config["agent"]["train"]
        }
    )
    return "; ".join(f"every {e:,} env steps on {n} episodes" for e, n in got) or "—"


# --- the results table ----------------------------------------------------------------------

TABLE_1_NOTES = (
    "one row per scenario, agent and metric: value, lo-hi its Wilson 95 % interval (rates "
    "pooled over the seeds' episodes; CTR over their failures), sd the sd over seeds, n "
    "the episodes, failures or trainings it is over",
    *(f"{metric}: {what}" for metric, what in D.METRICS),
    "final evaluation: the final checkpoint on the profile's eval_episodes per seed; learning "
    "curve: the first evaluation with the highest success rate of each training, means over "
    "seeds (the thesis's 'best policy'; a maximum over evaluations is biased upwards)",
    "paper: value: the thesis's (§7): success % and collision % where Fig. 6's trend lines "
    "converge (DRQN, DQN); best ... the best policies of Figs. 4-5 (DRQN with all methods, "
    "without replay, without dropout); it names no crossing, so they stand beside both",
    "the thesis's CTR of DRQN and DQN follows from its rates: 0.85 / 2.8 = 30 % and "
    "1.75 / 12.5 = 14 % (derived, not stated); Fig. 7 states no number",
)


def _table1(ctx: ReportContext) -> FrameTable:
    check_scenario(ctx)
    frame = D.results_frame(ctx, D.plan_scenarios(ctx, "eval"))
    return FrameTable(
        title=TABLE_1.title,
        frame=frame,
        notes=(
            *TABLE_1_NOTES,
            f"learning curves: the greedy policy {_schedule(ctx)} (the plan's train tables)",
        ),
    )


# --- Figs. 4-7 --------------------------------------------------------------------------------


def _figure(number: str, agents: tuple[str, ...], metrics: tuple[str, ...], colors):
    def build(ctx: ReportContext) -> FigureReport:
        from tram.report.paper_a.figures import figure_learning

        check_scenario(ctx)
        trained = {j.scenario for j in ctx.jobs if j.kind == "train" and j.agent in agents}
        scenarios = [s for s in D.plan_scenarios(ctx, "train") if s in trained]
        df = D.curves_frame(ctx, agents, scenarios)
        if df.empty:
            raise no_runs(
                ctx, f"finished trainings of {' or '.join(map(repr, agents))}", f"figure {number}"
            )
        spec = FIGURES[number]
        path = figure_learning(
            df, figure_path(ctx, f"paperA-fig{number}"), spec.title, agents, metrics, colors
        )
        shown = ("scenario", "agent", "seeds", "train_episodes_mean")
        for m in metrics:
            shown += (f"{m}_mean", f"{m}_sd")
        return FigureReport(path, df, "step", shown=shown)

    return build


FIGURES: dict[str, ReportSpec] = {}
for number, agents, metrics, colors, title in (
    (
        "4",
        (DRQN, NO_REPLAY),
        ("success_rate", "ctr"),
        ("tab:red", "tab:blue"),
        "Paper A Fig. 4: success rate and CTR over training, DRQN with and without replay",
    ),
    (
        "5",
        (DRQN, NO_DROPOUT),
        ("success_rate", "ctr"),
        ("tab:gray", "tab:red"),
        "Paper A Fig. 5: success rate and CTR over training, DRQN with and without dropout",
    ),
    (
        "6",
        (DRQN, DQN),
        ("success_rate", "collision_rate"),
        ("tab:red", "tab:green"),
        "Paper A Fig. 6: success and collision rates over training, DRQN vs DQN, mixed intentions",
    ),
    (
        "7",
        (DRQN, FULLY_CONNECTED),
        ("success_rate",),
        ("tab:brown", "tab:cyan"),
        "Paper A Fig. 7: success rate over training, shared weights vs fully connected DRQN",
    ),
):
    FIGURES[number] = register_report(
        ReportSpec(
            paper="A",
            number=number,
            kind="figure",
            title=title,
            experiment=EXPERIMENT,
            build=_figure(number, agents, metrics, colors),
        )
    )

TABLE_1 = register_report(
    ReportSpec(
        paper="A",
        number="1",
        kind="table",
        title="Paper A §7: success, collisions, CTR and return per agent and crossing",
        experiment=EXPERIMENT,
        build=_table1,
    )
)
