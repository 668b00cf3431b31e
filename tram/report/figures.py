"""Outcome figures from the database (matplotlib, PNG or PDF by the output's suffix): outcome
shares with Wilson intervals and success time against any x (a threshold axis, traffic
density), as every paper draws them; a paper's own figures are in its subpackage."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines tram runs on
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from tram.contract.envs import OutcomeSpec  # noqa: E402
from tram.report.tables import POINTS, build_outcome_table, rate_columns  # noqa: E402
from tram.store.db import Store  # noqa: E402


def _record(x_name: str, x, scenario: str, row) -> dict:
    """One figure point: a table row's outcome shares, intervals and success time at x."""
    rec = {
        x_name: x,
        "scenario": scenario,
        "agent": row.agent,
        "profile": row.profile,
        "seeds": row.seeds,
        "episodes": row.episodes,
        "success_time_s": row.success_time,
        "success_time_seed_sd": row.success_time_sd,
    }
    rec.update(rate_columns(row.rates))  # the env kind's outcome labels, in its order
    return rec


def threshold_frame(
    store: Store,
    agent: str,
    axis: str = "zeta_threshold",
    scenario: str = "paperD-4cars",
    profile: str | None = None,
    run_keys=None,
    profile_label: str | None = None,
) -> pd.DataFrame:
    """Outcome shares and success time per value of a threshold axis (Paper D Fig. 8:
    zeta_threshold), from the rows of `agent` that have the axis."""
    table = build_outcome_table(
        store,
        POINTS,
        scenario=scenario,
        profile=profile_label if run_keys is not None else profile,
        agents=[agent],
        run_keys=run_keys,
    )
    df = pd.DataFrame.from_records(
        [
            _record(axis, row.thresholds[axis], scenario, row)
            for row in table.rows
            if axis in row.thresholds
        ]
    )
    return df.sort_values(axis).reset_index(drop=True) if not df.empty else df


def wilson_err(df, name: str) -> list:
    """Matplotlib's [below, above] error of column `<name>_pct` from its `_lo` / `_hi` bounds,
    clipped at 0: matplotlib refuses negative errors, and a bound computed apart from the
    estimate may sit a rounding error on the wrong side of it."""
    pct = df[f"{name}_pct"]
    return [(pct - df[f"{name}_lo"]).clip(lower=0), (df[f"{name}_hi"] - pct).clip(lower=0)]


def figure_outcomes(
    df: pd.DataFrame,
    x: str,
    xlabel: str,
    output: Path,
    title: str,
    outcomes: OutcomeSpec | None = None,
) -> Path:
    """Outcome shares (with Wilson intervals) and success time (±sd over seeds) against x;
    one curve per outcome label of `outcomes` (default: every `<label>_pct` column)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    labels = outcomes.labels if outcomes else [c[:-4] for c in df.columns if c.endswith("_pct")]
    colors = outcomes.colors if outcomes else {}
    for o in labels:
        if f"{o}_pct" not in df or (df[f"{o}_pct"] == 0).all():
            continue
        ax1.errorbar(
            df[x],
            df[f"{o}_pct"],
            yerr=wilson_err(df, o),
            marker="o",
            capsize=3,
            label=o.replace("_", " "),
            color=colors.get(o),
        )
    ax1.set(xlabel=xlabel, ylabel="outcome %", ylim=(0, 100))
    ax1.legend()
    ax2.errorbar(
        df[x],
        df["success_time_s"],
        yerr=df["success_time_seed_sd"].fillna(0),
        marker="o",
        capsize=3,
        color="black",
    )
    ax2.set(xlabel=xlabel, ylabel="success time s")
    if x == "n_cars":
        for ax in (ax1, ax2):
            ax.set_xticks(sorted(df[x].unique()))
    fig.suptitle(title + "\n(bars: Wilson 95 % interval; success time: ±sd over seeds)")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output
