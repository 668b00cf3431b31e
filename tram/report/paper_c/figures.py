"""Paper C's figures drawn from their frames (tram.report.paper_c.reports, .data): PNG or PDF
by suffix."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Rectangle

from tram.report.figures import wilson_err

#: Paper C's actions (Sect. 3.2) and a_safe (Sect. 3.3), in the env's index order.
ACTION_NAMES = ("take_way", "give_way", "follow_1", "follow_2", "follow_3", "follow_4")
ACTION_COLORS = {
    0: "tab:green",
    1: "tab:orange",
    2: "tab:blue",
    3: "tab:cyan",
    4: "tab:olive",
    5: "tab:pink",
    6: "tab:red",
}


def _save(fig, output: Path) -> Path:
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output


def _band(ax, x, mean, sd, color, **kw):
    ax.plot(x, mean, color=color, **kw)
    if sd is not None and np.isfinite(sd).any():
        ax.fill_between(
            x,
            mean - np.nan_to_num(sd),
            mean + np.nan_to_num(sd),
            color=color,
            alpha=0.2,
            linewidth=0,
        )


def figure_learning(df: pd.DataFrame, output: Path, title: str) -> Path:
    """Fig. 4: goal proportion (dashed) and return (solid) over training steps, ±sd over seeds."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for i, (agent, g) in enumerate(df.groupby("agent", sort=True)):
        c = f"C{i}"
        seeds = int(g["seeds"].max())
        _band(
            ax,
            g["step"],
            g["mean_return_mean"],
            g["mean_return_sd"],
            c,
            label=f"{agent} return ({seeds} seeds)",
        )
        _band(
            ax,
            g["step"],
            g["goal_rate_mean"],
            g["goal_rate_sd"],
            c,
            linestyle="--",
            label=f"{agent} goal proportion",
        )
    ax.set(xlabel="training steps", ylabel="return / goal proportion", ylim=(-1.05, 1.05))
    ax.legend(fontsize="small", loc="lower right")
    ax.grid(alpha=0.3)
    fig.suptitle(title + "\n(shaded: ±sd over seeds)", fontsize=10)
    return _save(fig, output)


def figure_cv(df: pd.DataFrame, output: Path, title: str) -> Path:
    """Fig. 5: c_v of the chosen action over training: mean, percentiles 10-90 and 1-99."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for i, (agent, g) in enumerate(df.groupby("agent", sort=True)):
        c = f"C{i}"
        ax.fill_between(
            g["step"],
            g["cv_p01_mean"],
            g["cv_p99_mean"],
            color=c,
            alpha=0.15,
            linewidth=0,
            label=f"{agent} percentiles 1-99",
        )
        ax.fill_between(
            g["step"],
            g["cv_p10_mean"],
            g["cv_p90_mean"],
            color=c,
            alpha=0.35,
            linewidth=0,
            label=f"{agent} percentiles 10-90",
        )
        ax.plot(g["step"], g["cv_mean_mean"], color=c, label=f"{agent} mean")
    ax.set(xlabel="training steps", ylabel="c_v of the chosen action", yscale="log")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3, which="both")
    fig.suptitle(
        title + "\n(each statistic over the test episodes' decisions, averaged over seeds)",
        fontsize=10,
    )
    return _save(fig, output)


def figure_trace(df: pd.DataFrame, output: Path, title: str, c_v_safe: float | None) -> Path:
    """Fig. 6: c_v over the decisions before a collision (t = 0 at the collision)."""
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for a, name in enumerate(ACTION_NAMES):
        col = f"cv_{name}"
        if col in df and df[col].notna().any():
            ax.plot(
                df["t_to_end"],
                df[col],
                color=ACTION_COLORS[a],
                alpha=0.45,
                linewidth=1,
                label=name.replace("_", " "),
            )
    ax.plot(
        df["t_to_end"],
        df["cv_chosen"],
        color="black",
        marker=".",
        linewidth=2,
        label="chosen action",
    )
    if c_v_safe is not None and np.isfinite(c_v_safe):
        ax.axhline(c_v_safe, color="tab:red", linestyle=":", label=f"c_v_safe = {c_v_safe:g}")
    ax.set(xlabel="time before the end of the episode, s", ylabel="c_v", yscale="log")
    ax.legend(fontsize="small", ncol=2)
    ax.grid(alpha=0.3, which="both")
    fig.suptitle(title, fontsize=10)
    return _save(fig, output)


def figure_ood(df: pd.DataFrame, output: Path, title: str) -> Path:
    """Fig. 7: collisions and a_safe use against the set speed (Wilson 95 % bars)."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for i, (label, g) in enumerate(df.groupby("label", sort=False)):
        g = g.sort_values("ood_speed")
        c = f"C{i}"
        ax1.errorbar(
            g["ood_speed"],
            g["collision_pct"],
            yerr=wilson_err(g, "collision"),
            marker="o",
            capsize=3,
            color=c,
            label=label,
        )
        if g["fallback_pct"].notna().any():
            ax2.errorbar(
                g["ood_speed"],
                g["fallback_pct"],
                yerr=wilson_err(g, "fallback"),
                marker="s",
                capsize=3,
                color=c,
                label=label,
            )
    ax1.set(xlabel="set speed of the surrounding vehicles, m/s", ylabel="collisions %")
    ax2.set(
        xlabel="set speed of the surrounding vehicles, m/s",
        ylabel="episodes with a_safe used at least once %",
        ylim=(0, 100),
    )
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    ax1.set_ylim(bottom=0)
    fig.suptitle(
        title + "\n(bars: Wilson 95 % interval over episodes pooled over seeds)", fontsize=10
    )
    return _save(fig, output)


def _scene(ax, frame, replay, view: float) -> None:
    """The crossing at one decision: ego left to right (colour = its action), lane 0's cars
    from the top, lane 1's (bidirectional crossing) from the bottom; stopping cars hatched."""
    W, L = replay.lane_width, replay.car_length
    lanes = 2 if replay.bidirectional else 1
    ax.add_patch(Rectangle((-view, 0), 2 * view, W, color="0.88"))
    for lane in range(lanes):
        ax.add_patch(Rectangle((lane * W, -view), W, 2 * view, color="0.88"))
    ax.add_patch(
        Rectangle((-frame.ego_p - L, 0.4), L, W - 0.8, color=ACTION_COLORS.get(frame.action, "k"))
    )
    for lane, p, v, stops in frame.cars:
        y = W + p if lane == 0 else -p - L  # front bumper p before the zone, towards it
        ax.add_patch(
            Rectangle(
                (lane * W + 0.4, y),
                W - 0.8,
                L,
                facecolor="tab:gray",
                hatch="//" if stops else None,
                edgecolor="k",
                linewidth=0.5,
            )
        )
        ax.text(lane * W + W + 0.6, y + L / 2, f"{v:.0f}", fontsize=7, va="center", clip_on=True)
    ax.set_xlim(-view, 15)
    ax.set_ylim(-view, view)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"t = {frame.t:.1f} s", fontsize=8)


def figure_ood_episode(
    runs: dict[str, object], output: Path, title: str, c_v_safe: float, n_panels: int = 6
) -> Path:
    """Fig. 8: one episode, a row of scenes per policy and c_v of the chosen action below."""
    names = list(runs)
    # wide enough for ego's start (50-60 m before the zone) and every car on the way
    reach = [f.ego_p for r in runs.values() for f in r.frames]
    reach += [p for r in runs.values() for f in r.frames for _, p, _, _ in f.cars]
    view = max(20.0, min(max(reach) + 8.0, 70.0))
    fig = plt.figure(figsize=(2.4 * n_panels, 2.6 * len(names) + 3.2), constrained_layout=True)
    grid = fig.add_gridspec(len(names) + 1, n_panels, height_ratios=[1] * len(names) + [1.3])
    for r, name in enumerate(names):
        rep = runs[name]
        pick = np.unique(
            np.linspace(0, len(rep.frames) - 1, min(n_panels, len(rep.frames))).round().astype(int)
        )
        for c, i in enumerate(pick):
            ax = fig.add_subplot(grid[r, c])
            _scene(ax, rep.frames[i], rep, view)
            if c == 0:
                ax.set_ylabel(f"{name}\n({rep.outcome})", fontsize=8)
    ax = fig.add_subplot(grid[len(names), :])
    for r, name in enumerate(names):
        rep = runs[name]
        t = [f.t for f in rep.frames]
        ax.plot(
            t,
            [f.cv_chosen for f in rep.frames],
            marker=".",
            color=f"C{r}",
            label=f"{name}: c_v of the chosen action ({rep.outcome})",
        )
        fb = [f.t for f in rep.frames if f.fallback]
        if fb:
            ax.scatter(
                fb,
                [f.cv_chosen for f in rep.frames if f.fallback],
                color="tab:red",
                zorder=3,
                label=f"{name}: a_safe",
            )
    if np.isfinite(c_v_safe):
        ax.axhline(c_v_safe, color="tab:red", linestyle=":", label=f"c_v_safe = {c_v_safe:g}")
    ax.set(xlabel="episode time, s", ylabel="c_v", yscale="log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    colors = (
        ", ".join(
            f"{n.replace('_', ' ')} = {ACTION_COLORS[a].split(':')[1]}"
            for a, n in enumerate(ACTION_NAMES)
        )
        + ", a_safe = red"
    )
    fig.suptitle(
        f"{title}\nego colour: {colors}; hatched cars stop; numbers: speed m/s", fontsize=9
    )
    return _save(fig, output)


def figure_tradeoff(df: pd.DataFrame, output: Path, title: str) -> Path:
    """Collisions against timeouts, one line per condition (in distribution, each set speed)
    through the c_v_safe values (labelled; inf = without the criterion, auto starred), Wilson
    95 % bars on both axes."""
    fig, ax = plt.subplots(figsize=(8.5, 6), constrained_layout=True)
    for i, (cond, g) in enumerate(df.groupby("condition", sort=False)):
        c = f"C{i}"
        fixed = g[g["c_v_safe"].notna()].sort_values("c_v_safe")
        auto = g[g["c_v_safe_auto"].notna()]
        for part, marker in ((fixed, "o"), (auto, "*")):
            if part.empty:
                continue
            ax.errorbar(
                part["timeout_pct"],
                part["collision_pct"],
                xerr=wilson_err(part, "timeout"),
                yerr=wilson_err(part, "collision"),
                marker=marker,
                markersize=12 if marker == "*" else 5,
                linestyle="-" if marker == "o" else "none",
                capsize=2,
                color=c,
                alpha=0.9,
                label=cond if marker == "o" or fixed.empty else None,
            )
        for _, r in fixed.iterrows():
            word = "inf" if np.isinf(r["c_v_safe"]) else f"{r['c_v_safe']:g}"
            ax.annotate(
                word,
                (r["timeout_pct"], r["collision_pct"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
                color=c,
            )
        for _, r in auto.iterrows():
            ax.annotate(
                f"auto p{r['c_v_safe_auto']:g}",
                (r["timeout_pct"], r["collision_pct"]),
                fontsize=7,
                xytext=(4, -9),
                textcoords="offset points",
                color=c,
            )
    ax.set(
        xlabel="timeouts % (ego waits too long)",
        ylabel="collisions % (linear below 1, log above)",
    )
    ax.set_xlim(left=0)
    # in distribution collisions are below 1 %, out of it up to ~30 %: linear below 1, log above
    ax.set_yscale("symlog", linthresh=1.0, linscale=1.5)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", title="condition")
    ax.set_title(
        title + "\n(labels: c_v_safe; ★ auto; bars: Wilson 95 % intervals, seeds pooled)",
        fontsize=10,
    )
    return _save(fig, output)
