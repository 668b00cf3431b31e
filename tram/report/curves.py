"""Learning curves: the metrics training runs store at each of their evaluations.

Any paper's learning-curve figure (Paper C Figs. 4-5) reads the plan's training jobs
(`train_jobs`), their metrics (`metrics_frame`) and the mean and sd over seeds per step
(`over_seeds`); `tram report --curves KEY` plots every metric of named train runs
(`curves_frame`, `figure_curves`, the numbers in `curves_csv_frame`).

A metric's step counts what the run's training says (`TrainOutput.metric_unit`, in the run's
summary): env steps for the DQN family, episodes for an online learner; a run recorded before
it was recorded counts env steps.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import select

from tram.errors import TramError
from tram.report.tables import _chunks
from tram.store.db import Store
from tram.store.models import Metric, Run


def train_jobs(ctx, scenario: str, agents: list[str] | None = None) -> dict[str, Any]:
    """The plan's training jobs on `scenario` (key -> Job)."""
    return {
        j.key: j
        for j in ctx.jobs
        if j.kind == "train" and j.scenario == scenario and (agents is None or j.agent in agents)
    }


def metrics_frame(store, jobs: dict[str, Any], names: tuple[str, ...]) -> pd.DataFrame:
    """(agent, seed, key, step, name, value) of finished training runs' metrics `names`."""
    rows = []
    with store.session() as s:
        for chunk in _chunks(sorted(jobs)):
            done = set(s.scalars(select(Run.key).where(Run.key.in_(chunk), Run.status == "done")))
            rows += [
                r
                for r in s.execute(
                    select(Metric.run_key, Metric.step, Metric.name, Metric.value).where(
                        Metric.run_key.in_(sorted(done)), Metric.name.in_(names)
                    )
                ).all()
            ]
    df = pd.DataFrame(rows, columns=["key", "step", "name", "value"])
    df["agent"] = df["key"].map(lambda k: jobs[k].agent)
    df["seed"] = df["key"].map(lambda k: jobs[k].seed)
    df["value"] = pd.to_numeric(df["value"], errors="coerce")  # NULL is NaN
    return df


def over_seeds(df: pd.DataFrame, names: tuple[str, ...]) -> pd.DataFrame:
    """Per agent and step: mean and sd over seeds of each metric (the sd is NaN for one seed)."""
    wide = df.pivot_table(
        index=["agent", "seed", "step"], columns="name", values="value", aggfunc="mean"
    ).reset_index()
    out = []
    for (agent, step), g in wide.groupby(["agent", "step"]):
        rec = {"agent": agent, "step": int(step), "seeds": int(g["seed"].nunique())}
        for n in names:
            col = g[n].dropna() if n in g else pd.Series(dtype=float)
            rec[f"{n}_mean"] = float(col.mean()) if len(col) else math.nan
            rec[f"{n}_sd"] = float(col.std(ddof=1)) if len(col) > 1 else math.nan
        out.append(rec)
    return pd.DataFrame(out).sort_values(["agent", "step"]).reset_index(drop=True)


# --- `tram report --curves KEY`: every metric of named train runs ---------------------------

#: TrainOutput.metric_unit -> the x axis's label (another unit: its name, "_" as spaces)
UNIT_LABELS = {"env_steps": "environment steps", "episodes": "episodes"}


def metric_unit(summary: dict | None) -> str:
    """What a train run's metric steps count (its summary's `metric_unit`; default env steps,
    as for every run recorded before the unit was)."""
    return str((summary or {}).get("metric_unit") or "env_steps")


def unit_label(unit: str) -> str:
    return UNIT_LABELS.get(unit, unit.replace("_", " "))


def curves_unit(df: pd.DataFrame) -> str:
    """The one metric unit of a curves frame's runs (env steps for a frame without one)."""
    units = sorted(df["unit"].unique()) if "unit" in df else []
    return units[0] if units else "env_steps"


def curves_frame(store: Store, run_keys: list[str]) -> pd.DataFrame:
    """(run_key, step, name, value, label, agent, seed, unit) of the named train runs'
    metrics; runs whose steps count different units (env steps, episodes) are refused."""
    with store.session() as s:
        runs = {}
        for prefix in run_keys:
            found = s.scalars(select(Run).where(Run.key.startswith(prefix, autoescape=True))).all()
            if len(found) != 1:
                raise TramError(
                    f"{'no run' if not found else 'more than one run'} matches {prefix!r}",
                    "pass train-run keys listed by `tram runs --kind train`",
                )
            runs[found[0].key] = found[0]
        units = {k: metric_unit(r.summary) for k, r in runs.items()}
        if len(set(units.values())) > 1:
            raise TramError(
                "the runs count their metrics' steps in different units ("
                + "; ".join(
                    f"{u}: {', '.join(k[:8] for k in sorted(runs) if units[k] == u)}"
                    for u in sorted(set(units.values()))
                )
                + ")",
                "plot runs of one unit per `tram report --curves` call",
            )
        rows = s.execute(
            select(Metric.run_key, Metric.step, Metric.name, Metric.value).where(
                Metric.run_key.in_(list(runs))
            )
        ).all()
    df = pd.DataFrame(rows, columns=["run_key", "step", "name", "value"])
    df["label"] = df["run_key"].map(lambda k: f"{runs[k].agent} s{runs[k].seed} {k[:8]}")
    df["agent"] = df["run_key"].map(lambda k: runs[k].agent)
    df["seed"] = df["run_key"].map(lambda k: runs[k].seed)
    df["unit"] = df["run_key"].map(units)
    return df


def curves_csv_frame(df: pd.DataFrame) -> pd.DataFrame:
    """The numbers behind `figure_curves`: one line per run, step and metric, the step column
    named after the unit (env_steps | episodes)."""
    unit = curves_unit(df)
    out = df[["run_key", "agent", "seed", "step", "name", "value"]].rename(columns={"step": unit})
    return out.sort_values(["run_key", "name", unit], kind="stable").reset_index(drop=True)


def figure_curves(df: pd.DataFrame, output: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")  # files only; no display on the machines tram runs on
    import matplotlib.pyplot as plt

    names = sorted(df["name"].unique())
    xlabel = unit_label(curves_unit(df))
    cols = min(3, max(1, len(names)))
    rows = math.ceil(len(names) / cols) if names else 1
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.5 * cols, 3.2 * rows), squeeze=False, layout="constrained"
    )
    for ax, name in zip(axes.flat, names):
        for label, g in df[df["name"] == name].groupby("label"):
            g = g.sort_values("step")
            ax.plot(g["step"], g["value"], marker=".", label=label)
        ax.set(title=name, xlabel=xlabel)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    if names:  # outside the panels: with many runs an inside legend hides the first curves
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(
            handles, labels, loc="outside lower center", ncol=min(5, len(labels)), fontsize="small"
        )
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
