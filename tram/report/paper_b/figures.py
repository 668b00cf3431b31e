"""Paper B's Figs. 6-7 drawn from their frames (tram.report.paper_b.data.curves): one line
per controller, mean over seeds against the mean count of training episodes, ±sd shaded."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines tram runs on
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

#: the thesis's colours: MPC and SM
COLORS = {"MPC": "tab:blue", "SM": "tab:orange"}


def figure_curve(df: pd.DataFrame, metric: str, ylabel: str, title: str, output: Path) -> Path:
    """`metric`_mean ± `metric`_sd (fractions, drawn in %) per controller of `df` (over_seeds
    rows with a controller column) against train_episodes_mean."""
    fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    for controller, g in df.groupby("controller", sort=False):
        g = g.sort_values("step")
        x = g["train_episodes_mean"].to_numpy(float)
        mean = 100 * g[f"{metric}_mean"].to_numpy(float)
        sd = 100 * np.nan_to_num(g[f"{metric}_sd"].to_numpy(float))
        seeds = int(g["seeds"].max())
        color = COLORS.get(str(controller))
        ax.plot(x, mean, marker=".", color=color, label=f"{controller} ({seeds} seeds)")
        ax.fill_between(x, mean - sd, mean + sd, color=color, alpha=0.2, linewidth=0)
    ax.set(xlabel="training episodes (mean over seeds)", ylabel=ylabel, ylim=(-2, 102))
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(
        title + "\n(greedy evaluations on fixed episodes; shaded: ±sd over seeds)", fontsize=10
    )
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
