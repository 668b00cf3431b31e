"""Paper E's figures drawn from their frames (tram.report.paper_e.reports, .data): PNG or PDF
by the output's suffix."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines tram runs on
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from tram.report.paper_e.data import SETTINGS

#: a learner's colour in every figure
COLORS = {"mlemtrl": "tab:blue", "meta-mlemtrl": "tab:green", "psrl": "tab:orange"}
BAND = "shaded: ± standard error (sd/√n) over the n tasks"


def _save(fig, output: Path) -> Path:
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output


def _band(ax, g: pd.DataFrame, color, label: str) -> None:
    g = g.sort_values("step")
    x, mean, se = (g[c].to_numpy(dtype=float) for c in ("step", "mean", "se"))
    ax.plot(x, mean, color=color, label=label)
    if np.isfinite(se).any():
        se = np.nan_to_num(se)
        ax.fill_between(x, mean - se, mean + se, color=color, alpha=0.2, linewidth=0)


def _empty(ax, text: str = "no runs") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="grey")


def figure_rewards(
    df: pd.DataFrame,
    output: Path,
    title: str,
    envs: Sequence[str],
    agents: Sequence[str],
    labels: dict[str, str],
) -> Path:
    """Fig. 2: mean cumulative reward over env steps ± SE, a panel per environment (columns)
    and setting (rows), a line per agent."""
    settings = list(SETTINGS.values())
    fig, axes = plt.subplots(
        len(settings),
        len(envs),
        figsize=(4.2 * len(envs), 3.3 * len(settings)),
        squeeze=False,
        layout="constrained",
    )
    for r, setting in enumerate(settings):
        for c, env in enumerate(envs):
            ax = axes[r][c]
            panel = df[(df["env"] == env) & (df["setting"] == setting)]
            for agent in agents:
                g = panel[panel["agent"] == agent]
                if g.empty:
                    continue
                n = int(g["n"].max())
                label = f"{labels.get(agent, agent)} (n = {n} tasks)"
                _band(ax, g, COLORS.get(agent), label)
            if panel.empty:
                _empty(ax)
            else:
                ax.legend(fontsize="x-small", loc="upper left")
            ax.set_title(f"{env}, {setting}", fontsize=10)
            ax.grid(alpha=0.3)
            if r == len(settings) - 1:
                ax.set_xlabel("environment steps")
            if c == 0:
                ax.set_ylabel("cumulative reward")
    fig.suptitle(f"{title}\n(mean over the novel tasks; {BAND})", fontsize=10)
    return _save(fig, output)


def figure_regret_kl(
    df: pd.DataFrame,
    output: Path,
    title: str,
    slope: float,
    intercept: float,
    agent_label: str,
) -> Path:
    """Fig. 3: log-log scatter of final cumulative regret against KL(target || best proxy),
    runs with regret > 0 only, and a least-squares line in log-log space."""
    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    shown = df[df["shown"]]
    markers = {"realisable": ("o", "tab:purple"), "non-realisable": ("^", "tab:red")}
    for setting, (marker, color) in markers.items():
        g = shown[shown["setting"] == setting]
        if len(g):
            ax.scatter(
                g["kl"], g["regret"], marker=marker, color=color, label=f"{setting} ({len(g)})"
            )
    if math.isfinite(slope) and len(shown):
        lo, hi = float(shown["kl"].min()), float(shown["kl"].max())
        x = np.logspace(math.log10(lo), math.log10(hi), 50)
        ax.plot(
            x,
            10**intercept * x**slope,
            color="tab:blue",
            linewidth=2.5,
            label=f"least squares in log-log: slope {slope:.3g}",
        )
    if len(shown):
        ax.set(xscale="log", yscale="log")
        ax.legend(fontsize="small")
    else:
        _empty(ax, "no run with regret > 0" if len(df) else "no runs")
    cost = bool(len(df)) and (df["measure"] == "cumulative_cost_regret").all()
    ylabel = "final regret in the planner's quadratic cost" if cost else "final regret"
    ax.set(xlabel="KL(target ‖ best proxy in the hull) per transition", ylabel=ylabel)
    ax.grid(alpha=0.3, which="both")
    left = len(df) - len(shown)
    fig.suptitle(
        f"{title}, {agent_label}\n{len(shown)} of {len(df)} runs shown: {left} with zero or "
        "negative regret (or KL) left out, as the thesis shows non-zero regret only\n"
        "line: least squares of log regret on log KL (the thesis fits a Gaussian process)"
        + (
            "\nregret in cost (sum of x'Qx + u'Ru against the oracle's, same episodes): "
            "the reward, one per step, saturates"
            if cost
            else ""
        ),
        fontsize=9,
    )
    return _save(fig, output)


def figure_ablation(df: pd.DataFrame, output: Path, title: str) -> Path:
    """Fig. 4: Meta-MLEMTRL's prior p on Chain, mean cumulative reward ± SE per p, a panel per
    setting."""
    settings = list(SETTINGS.values())
    fig, axes = plt.subplots(
        1, len(settings), figsize=(5.2 * len(settings), 3.8), squeeze=False, layout="constrained"
    )
    ps = sorted(df["p"].unique()) if len(df) else []
    cmap = plt.get_cmap("viridis")
    for c, setting in enumerate(settings):
        ax = axes[0][c]
        panel = df[df["setting"] == setting]
        for i, p in enumerate(ps):
            g = panel[panel["p"] == p]
            if g.empty:
                continue
            note = " (MLEMTRL)" if p == 1.0 else " (MLE)" if p == 0.0 else ""
            color = cmap(i / max(1, len(ps) - 1))
            _band(ax, g, color, f"p = {p:g}{note}, n = {int(g['n'].max())}")
        if panel.empty:
            _empty(ax)
        else:
            ax.legend(fontsize="x-small", loc="upper left")
        ax.set(title=f"Chain, {setting}", xlabel="environment steps")
        ax.grid(alpha=0.3)
        if c == 0:
            ax.set_ylabel("cumulative reward")
    fig.suptitle(f"{title}\n(mean over the novel tasks; {BAND})", fontsize=10)
    return _save(fig, output)
