"""The toy paper's reports: cumulative regret per agent (a table of any frame) and its curve."""

from __future__ import annotations

import pandas as pd

from tram.report.curves import metrics_frame, over_seeds, train_jobs
from tram.report.registry import FigureReport, ReportSpec, register_report
from tram.report.tables import FrameTable


def _final_regret(ctx) -> pd.DataFrame:
    jobs = train_jobs(ctx, ctx.scenario or "chain")
    df = metrics_frame(ctx.store, jobs, ("cumulative_regret",))
    last = df.sort_values("step").groupby(["agent", "seed"]).tail(1)
    out = last.groupby("agent")["value"].agg(["mean", "std", "count"]).reset_index()
    return out.rename(columns={"mean": "regret_mean", "std": "regret_sd", "count": "seeds"})


def table_regret(ctx) -> FrameTable:
    return FrameTable(
        title="Toy chain: cumulative regret at the end of training",
        frame=_final_regret(ctx),
        notes=("mean and sd over seeds",),
    )


def figure_regret(ctx) -> FigureReport:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    jobs = train_jobs(ctx, ctx.scenario or "chain")
    curve = over_seeds(
        metrics_frame(ctx.store, jobs, ("cumulative_regret",)), ("cumulative_regret",)
    )
    fig, ax = plt.subplots(figsize=(5, 3))
    for agent, g in curve.groupby("agent"):
        ax.plot(g["step"], g["cumulative_regret_mean"], label=agent)
    ax.set_xlabel("episodes")
    ax.set_ylabel("cumulative regret")
    ax.legend()
    path = ctx.output or ctx.store.artifact_root.parent / "toy-regret.png"
    fig.savefig(path)
    plt.close(fig)
    return FigureReport(path=path, frame=curve, x="step", shown=("cumulative_regret_mean",))


register_report(
    ReportSpec(
        paper="Z",
        number="1",
        kind="table",
        title="cumulative regret",
        experiment="toy",
        build=table_regret,
        scenario="chain",
    )
)
register_report(
    ReportSpec(
        paper="Z",
        number="1",
        kind="figure",
        title="cumulative regret curve",
        experiment="toy",
        build=figure_regret,
        scenario="chain",
    )
)
