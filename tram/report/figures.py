"""Thesis figures from the database (matplotlib, PNG or PDF by the output's suffix)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines tram runs on
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
from sqlalchemy import select  # noqa: E402

from tram.report.tables import TableSpec, build_outcome_table  # noqa: E402
from tram.runner.envs import OutcomeSpec  # noqa: E402
from tram.store.db import Store  # noqa: E402
from tram.store.models import Metric, Run  # noqa: E402

#: Figure points are outcome-table rows without the paper's values.
_POINTS = TableSpec("", "figure points", "", {}, training_time=False)

DENSITY_SCENARIOS = {1: "paperD-1car", 2: "paperD-2cars", 3: "paperD-3cars", 4: "paperD-4cars"}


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
    for o, r in row.rates.items():  # the env kind's outcome labels, in its order
        rec.update({f"{o}_pct": r.value, f"{o}_lo": r.lo, f"{o}_hi": r.hi})
    return rec


def density_frame(
    store: Store,
    agent: str,
    profile: str | None = None,
    scenarios: dict[int, str] | None = None,
    run_keys=None,
    profile_label: str | None = None,
) -> pd.DataFrame:
    """The numbers behind Paper D Fig. 5: outcome shares and success time per car count
    (only runs in `run_keys`, the plan's, where given; see build_outcome_table)."""
    recs = []
    for n_cars, scen in (scenarios or DENSITY_SCENARIOS).items():
        table = build_outcome_table(
            store,
            _POINTS,
            scenario=scen,
            profile=profile_label if run_keys is not None else profile,
            agents=[agent],
            run_keys=run_keys,
        )
        recs += [_record("n_cars", n_cars, scen, row) for row in table.rows]
    return pd.DataFrame.from_records(recs)


def threshold_frame(
    store: Store,
    agent: str,
    axis: str = "zeta_threshold",
    scenario: str = "paperD-4cars",
    profile: str | None = None,
    run_keys=None,
    profile_label: str | None = None,
) -> pd.DataFrame:
    """The numbers behind Paper D Fig. 8: outcome shares and success time per threshold."""
    table = build_outcome_table(
        store,
        _POINTS,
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


def figure_episode(
    store: Store,
    agent: str,
    output: Path,
    episode: int = 0,
    scenario: str = "paperD-4cars",
    experiment: str = "paperD",
) -> Path:
    """Paper D Fig. 6: one evaluation episode of a belief agent, with its intention bars."""
    from tram.agents.registry import agent_kinds
    from tram.errors import TramError
    from tram.report.episode_strip import collect_episode, render_episode
    from tram.runner.envs import env_kinds

    with store.session() as s:
        run = s.scalars(
            select(Run)
            .where(
                Run.agent == agent,
                Run.kind == "eval",
                Run.status == "done",
                Run.scenario == scenario,
            )
            .order_by(Run.ended_at.desc())
        ).first()
    if run is None:
        raise TramError(
            f"no finished evaluation of agent {agent!r} on {scenario!r}",
            f"run `tram sweep {experiment}` first, or pass --agent",
        )
    cfg = run.config
    kind = agent_kinds()[cfg["agent"]["kind"]]
    ck = store.checkpoint_file(cfg["weights"]) if cfg.get("weights") else None
    env = cfg["env"]
    layout = env_kinds()[env["kind"]].layout(
        env["params"], kind.observation(cfg["agent"]["params"])
    )
    policy = kind.build(
        cfg["agent"]["params"],
        layout,
        str(ck) if ck else None,
        cfg.get("thresholds", {}),
        env_params=env["params"],
        episode_seed=cfg["episode_seed"],
    )
    if not hasattr(policy, "filter"):
        raise TramError(
            f"agent {agent!r} keeps no particle filter to draw",
            "pick a belief agent: qmdp, qmdp-ie, qid or qpf",
        )
    from tram.sim.params import IntersectionParams

    frames, _ = collect_episode(
        policy,
        IntersectionParams.from_dict(env["params"]),
        seed=cfg["episode_seed"],
        episode=episode,
    )
    return Path(render_episode(frames, output))


def curves_frame(store: Store, run_keys: list[str]) -> pd.DataFrame:
    with store.session() as s:
        runs = {}
        for prefix in run_keys:
            found = s.scalars(select(Run).where(Run.key.startswith(prefix, autoescape=True))).all()
            if len(found) != 1:
                from tram.errors import TramError

                raise TramError(
                    f"{'no run' if not found else 'more than one run'} matches {prefix!r}",
                    "pass train-run keys listed by `tram runs --kind train`",
                )
            runs[found[0].key] = found[0]
        rows = s.execute(
            select(Metric.run_key, Metric.step, Metric.name, Metric.value).where(
                Metric.run_key.in_(list(runs))
            )
        ).all()
    df = pd.DataFrame(rows, columns=["run_key", "step", "name", "value"])
    df["label"] = df["run_key"].map(lambda k: f"{runs[k].agent} s{runs[k].seed} {k[:8]}")
    return df


def figure_curves(df: pd.DataFrame, output: Path) -> Path:
    names = sorted(df["name"].unique())
    cols = min(3, max(1, len(names)))
    rows = math.ceil(len(names) / cols) if names else 1
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.5 * cols, 3.2 * rows), squeeze=False, layout="constrained"
    )
    for ax, name in zip(axes.flat, names):
        for label, g in df[df["name"] == name].groupby("label"):
            g = g.sort_values("step")
            ax.plot(g["step"], g["value"], marker=".", label=label)
        ax.set(title=name, xlabel="environment steps")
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
