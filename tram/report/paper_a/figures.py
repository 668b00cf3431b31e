"""Paper A's learning-curve figures (Figs. 4-7) drawn from their frames
(tram.report.paper_a.data.curves_frame): PNG or PDF by suffix."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines tram runs on
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

#: metric -> (axis label, factor): rates and the CTR in percent, the return as it is
METRICS = {
    "success_rate": ("success rate %", 100.0),
    "ctr": ("collision / failures (CTR) %", 100.0),
    "collision_rate": ("collision rate %", 100.0),
    "mean_return": ("average episodic reward", 1.0),
}
#: the thesis's colours per figure's agents, in the order the figure names them
COLORS = ("tab:red", "tab:blue", "tab:green", "tab:brown", "tab:cyan")


def figure_learning(
    df: pd.DataFrame,
    output: Path,
    title: str,
    agents: Sequence[str],
    metrics: Sequence[str],
    colors: Sequence[str] = COLORS,
) -> Path:
    """One column per scenario, one row per metric: each agent's mean over seeds against its
    mean count of training episodes, shaded ±sd over seeds."""
    scenarios = list(dict.fromkeys(df["scenario"]))
    fig, axes = plt.subplots(
        len(metrics),
        len(scenarios),
        figsize=(5.2 * len(scenarios), 3.0 * len(metrics) + 0.8),
        squeeze=False,
        sharex="col",
        layout="constrained",
    )
    for j, scenario in enumerate(scenarios):
        for i, metric in enumerate(metrics):
            ax = axes[i, j]
            name, factor = METRICS[metric]
            for k, agent in enumerate(agents):
                g = df[(df["scenario"] == scenario) & (df["agent"] == agent)].sort_values("step")
                if g.empty:
                    continue
                x = g["train_episodes_mean"].to_numpy(float)
                mean = factor * g[f"{metric}_mean"].to_numpy(float)
                sd = factor * np.nan_to_num(g[f"{metric}_sd"].to_numpy(float))
                color = colors[k % len(colors)]
                seeds = int(g["seeds"].max())
                label = f"{g['label'].iloc[0]} ({seeds} seed{'' if seeds == 1 else 's'})"
                ax.plot(x, mean, color=color, marker=".", label=label)
                ax.fill_between(x, mean - sd, mean + sd, color=color, alpha=0.2, linewidth=0)
            if factor == 100.0:
                ax.set_ylim(-2, 102)
            ax.set(ylabel=name)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(scenario, fontsize=10)
            if i == len(metrics) - 1:
                ax.set_xlabel("training episodes (mean over seeds)")
        axes[0, j].legend(fontsize="small", loc="best")
    fig.suptitle(
        title + "\n(greedy evaluations on fixed episodes; shaded: ±sd over seeds)", fontsize=10
    )
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
