"""Thesis figures from the database (matplotlib, PNG or PDF by the output's suffix)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines tram runs on
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from sqlalchemy import select  # noqa: E402

from tram.report.tables import OUTCOMES, TABLES, build_outcome_table  # noqa: E402
from tram.store.db import Store  # noqa: E402
from tram.store.models import Metric, Run  # noqa: E402

COLORS = {"goal": "tab:green", "safe_stop": "tab:blue", "collision": "tab:red",
          "deadlock": "tab:orange", "timeout": "tab:gray"}

DENSITY_SCENARIOS = {1: "paperD-1car", 2: "paperD-2cars", 3: "paperD-3cars", 4: "paperD-4cars"}


def density_frame(store: Store, agent: str, profile: str | None = None,
                  scenarios: dict[int, str] | None = None) -> pd.DataFrame:
    """The numbers behind Paper D Fig. 5: outcome shares and success time per car count."""
    recs = []
    for n_cars, scen in (scenarios or DENSITY_SCENARIOS).items():
        table = build_outcome_table(store, TABLES["3"], scenario=scen, profile=profile,
                                    agents=[agent])
        for row in table.rows:
            rec = {"n_cars": n_cars, "scenario": scen, "agent": row.agent,
                   "profile": row.profile, "seeds": row.seeds, "episodes": row.episodes,
                   "success_time_s": row.success_time, "success_time_seed_sd": row.success_time_sd}
            for o in OUTCOMES:
                r = row.rates[o]
                rec.update({f"{o}_pct": r.value, f"{o}_lo": r.lo, f"{o}_hi": r.hi})
            recs.append(rec)
    return pd.DataFrame.from_records(recs)


def figure_density(df: pd.DataFrame, output: Path, title: str) -> Path:
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for o in OUTCOMES:
        if f"{o}_pct" not in df or (df[f"{o}_pct"] == 0).all():
            continue
        err = [df[f"{o}_pct"] - df[f"{o}_lo"], df[f"{o}_hi"] - df[f"{o}_pct"]]
        ax1.errorbar(df["n_cars"], df[f"{o}_pct"], yerr=err, marker="o", capsize=3,
                     label=o.replace("_", " "), color=COLORS[o])
    ax1.set(xlabel="cars on the crossing lane (per 50 m)", ylabel="outcome %", ylim=(0, 100),
            xticks=sorted(df["n_cars"].unique()))
    ax1.legend()
    sd = df["success_time_seed_sd"].fillna(0)
    ax2.errorbar(df["n_cars"], df["success_time_s"], yerr=sd, marker="o", capsize=3,
                 color="black")
    ax2.set(xlabel="cars on the crossing lane (per 50 m)", ylabel="success time s",
            xticks=sorted(df["n_cars"].unique()))
    fig.suptitle(title + " (bars: Wilson 95 % interval; success time: ±sd over seeds)")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output


def curves_frame(store: Store, run_keys: list[str]) -> pd.DataFrame:
    with store.session() as s:
        runs = {}
        for prefix in run_keys:
            found = s.scalars(select(Run).where(Run.key.like(f"{prefix}%"))).all()
            if len(found) != 1:
                from tram.errors import TramError

                raise TramError(f"{'no run' if not found else 'more than one run'} matches "
                                f"{prefix!r}", "pass train-run keys listed by `tram runs --kind train`")
            runs[found[0].key] = found[0]
        rows = s.execute(select(Metric.run_key, Metric.step, Metric.name, Metric.value)
                         .where(Metric.run_key.in_(list(runs)))).all()
    df = pd.DataFrame(rows, columns=["run_key", "step", "name", "value"])
    df["label"] = df["run_key"].map(lambda k: f"{runs[k].agent} s{runs[k].seed} {k[:8]}")
    return df


def figure_curves(df: pd.DataFrame, output: Path) -> Path:
    names = sorted(df["name"].unique())
    cols = min(3, max(1, len(names)))
    rows = math.ceil(len(names) / cols) if names else 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.2 * rows), squeeze=False,
                             constrained_layout=True)
    for ax, name in zip(axes.flat, names):
        for label, g in df[df["name"] == name].groupby("label"):
            g = g.sort_values("step")
            ax.plot(g["step"], g["value"], marker=".", label=label)
        ax.set(title=name, xlabel="environment steps")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    if names:
        axes.flat[0].legend(fontsize="small")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
