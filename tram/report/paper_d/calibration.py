"""Calibration of the Paper D intersection (issue 9): candidate rule sets beside the thesis.

`tram sweep calibrate-paperD` (round 3 at a converged budget: `calibrate-paperD-converged`,
`tram report --figure Dcal -x calibrate-paperD-converged`) evaluates every candidate rule set (scenarios named
`cal-<candidate>-<n>car[s]`, each at 1 and 4 cars) with the scripted agents and small-budget
DQNs; this report (`tram report --figure cal`, id Dcal) sets each candidate beside the figures the
thesis states for the agents it can compare:

- the Oracle DQN at 4 cars: Table 3, 84.50 / 14.45 / 1.05 / 0.00 % goal / safe stop /
  collision / deadlock;
- the DQN without intention at 1 car: §5.1, "without collisions, deadlocks, or safe stops";
- the DQN without intention at 4 cars: §5.1, "approximately 35 %" goal, "50 %" safe stop,
  "15 %" collision.

The thesis's DQN without intention is either on the true state (ch. 4.2: "two fully
observable MDPs") or on the noisy observation (§5.3 contrasts it with the Oracle "trained on
the true state"): a candidate is a rule set with one of the two (agents `dqn-true`, `dqn`),
labelled `<rules>/true` or `<rules>/noisy`.

Distance of a candidate: the mean, over those target rows, of the total variation distance
between the measured outcome shares and the thesis's, in percentage points,
TV = 1/2 sum_o |ours_o - thesis_o| over goal, safe stop, collision, deadlock and timeout
(timeout 0 in the thesis): the share of episodes that would have to change outcome. 0 is the
thesis; 100 is disjoint. Small budgets make it an estimate (one seed; see the profile).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from tram.errors import TramError
from tram.report.builders import figure_path
from tram.report.registry import (
    FigureReport,
    ReportContext,
    ReportSpec,
    register_report,
)
from tram.report.tables import POINTS, build_outcome_table, rate_columns

#: Agent names of the compared agents in experiments.toml: the Oracle DQN and the DQN without
#: intention, on the true state ("true", ch. 4.2) or on the noisy observation (D.12). A
#: candidate is a rule set and one of these variants.
ORACLE = "oracle-dqn"
NO_INTENTION = {"dqn-true": "true", "dqn": "noisy"}
SCRIPTED = ("always-take-way", "always-yield", "time-gap")
OUTCOMES = ("goal", "safe_stop", "collision", "deadlock", "timeout")
SCENARIO = re.compile(r"^cal-(?P<candidate>.+)-(?P<n>\d+)cars?$")


@dataclass(frozen=True)
class Target:
    """One row of figures the thesis states: agent, cars on the lane, outcome shares (%)."""

    key: str  # column prefix in the report
    agent: str
    n_cars: int
    shares: dict[str, float]
    source: str


TARGETS = (
    Target(
        "oracle4",
        ORACLE,
        4,
        {"goal": 84.50, "safe_stop": 14.45, "collision": 1.05, "deadlock": 0.0},
        "Table 3, Oracle DQN",
    ),
    Target(
        "dqn1",
        "dqn-true",
        1,
        {"goal": 100.0, "safe_stop": 0.0, "collision": 0.0, "deadlock": 0.0},
        "§5.1: low density, no collisions, deadlocks or safe stops",
    ),
    Target(
        "dqn4",
        "dqn-true",
        4,
        {"goal": 35.0, "safe_stop": 50.0, "collision": 15.0, "deadlock": 0.0},
        "§5.1: 4 cars, ~35 % goal, 50 % safe stop, 15 % collision",
    ),
)
#: Table 3's success time of the Oracle DQN (s), beside ours.
ORACLE_SUCCESS_TIME = 15.49

_SHORT = {"goal": "goal", "safe_stop": "safe", "collision": "coll", "deadlock": "dead"}


def total_variation(ours: dict[str, float], thesis: dict[str, float]) -> float:
    """1/2 sum |ours - thesis| over OUTCOMES, in percentage points (missing shares are 0)."""
    return 0.5 * sum(abs(ours.get(o, 0.0) - thesis.get(o, 0.0)) for o in OUTCOMES)


def candidates(ctx: ReportContext) -> dict[str, dict[int, str]]:
    """candidate -> {n_cars: scenario} from the experiment's `cal-*` scenarios."""
    out: dict[str, dict[int, str]] = {}
    for job in ctx.jobs:
        m = SCENARIO.match(job.scenario)
        if m:
            n = int(ctx.experiments.scenarios[job.scenario].params.get("n_cars", m["n"]))
            out.setdefault(m["candidate"], {})[n] = job.scenario
    return out


def calibration_detail(ctx: ReportContext) -> pd.DataFrame:
    """One row per (candidate, cars, agent): outcome shares with Wilson intervals, success time."""
    recs = []
    for cand, by_n in candidates(ctx).items():
        for n, scen in sorted(by_n.items()):
            table = build_outcome_table(
                ctx.store,
                POINTS,
                scenario=scen,
                profile=ctx.profile,
                run_keys=ctx.eval_keys(scen),
                outcomes=ctx.env_kind(scen).outcomes,
            )
            for row in table.rows:
                rec = {
                    "candidate": cand,
                    "n_cars": n,
                    "scenario": scen,
                    "agent": row.agent,
                    "episodes": row.episodes,
                    "seeds": row.seeds,
                    "success_time_s": row.success_time,
                }
                rec.update(rate_columns(row.rates))
                recs.append(rec)
    return pd.DataFrame.from_records(recs)


def _agent(t: Target, no_intention: str) -> str:
    return ORACLE if t.agent == ORACLE else no_intention


def calibration_frame(detail: pd.DataFrame) -> pd.DataFrame:
    """One row per candidate (rule set / variant of the DQN without intention): its distance
    to the thesis and the compared shares, then the thesis's own row (distance 0)."""
    recs = []
    for (rules, no_int), g in _candidate_groups(detail):
        rec: dict = {
            "candidate": f"{rules}/{NO_INTENTION.get(no_int, no_int)}",
            "rules": rules,
            "episodes": 0,
            "seeds": 0,
        }
        dists = []
        for t in TARGETS:
            hit = g[(g["agent"] == _agent(t, no_int)) & (g["n_cars"] == t.n_cars)]
            if hit.empty:
                continue
            r = hit.iloc[0]
            ours = {o: float(r.get(f"{o}_pct", 0.0)) for o in OUTCOMES}
            dists.append(total_variation(ours, t.shares))
            rec["episodes"] += int(r["episodes"])
            rec["seeds"] = max(rec["seeds"], int(r["seeds"]))
            for o in ("goal", "safe_stop", "collision", "deadlock"):
                rec[f"{t.key}_{_SHORT[o]}"] = ours[o]
            if t.key == "oracle4":
                rec["oracle4_time"] = float(r["success_time_s"])
            rec[f"{t.key}_tv"] = dists[-1]
        rec["distance_pp"] = sum(dists) / len(dists) if dists else math.nan
        rec["targets"] = len(dists)
        recs.append(rec)
    thesis: dict = {
        "candidate": "thesis",
        "rules": "thesis",
        "episodes": 0,
        "seeds": 0,
        "distance_pp": 0.0,
        "targets": len(TARGETS),
        "oracle4_time": ORACLE_SUCCESS_TIME,
    }
    for t in TARGETS:
        for o, v in t.shares.items():
            thesis[f"{t.key}_{_SHORT[o]}"] = v
        thesis[f"{t.key}_tv"] = 0.0
    df = pd.DataFrame.from_records(recs).sort_values("distance_pp", kind="stable")
    df = pd.concat([df, pd.DataFrame.from_records([thesis])], ignore_index=True)
    first = ["candidate", "episodes", "seeds", "distance_pp"]
    return df[first + [c for c in df.columns if c not in first]]


def _candidate_groups(detail: pd.DataFrame):
    """((rule set, no-intention agent), its rows) for every no-intention agent that ran."""
    for rules, g in detail.groupby("candidate", sort=False):
        variants = [a for a in NO_INTENTION if a in set(g["agent"])] or ["dqn-true"]
        for a in variants:
            yield (rules, a), g


#: The columns the terminal shows (the CSV has every one, the Oracle's success time
#: oracle4_time and each target's distance <target>_tv among them): <target>_<outcome> in %
#: of episodes, the distance in percentage points.
SHOWN = (
    "distance_pp",
    "oracle4_goal",
    "oracle4_safe",
    "oracle4_coll",
    "dqn1_goal",
    "dqn4_goal",
    "dqn4_safe",
    "dqn4_coll",
)


COLORS = {
    "goal": "tab:green",
    "safe_stop": "tab:blue",
    "collision": "tab:red",
    "deadlock": "tab:orange",
    "timeout": "tab:gray",
}


def draw_share_panel(ax, shares_by_label: list[tuple[str, dict[str, float] | None]], title: str):
    """One panel of stacked outcome bars, a row per label (None: no bar)."""
    for y, (_, shares) in enumerate(shares_by_label):
        if shares is None:
            continue
        left = 0.0
        for o in OUTCOMES:
            w = shares.get(o, 0.0)
            ax.barh(y, w, left=left, color=COLORS[o], label=o.replace("_", " ") if y == 0 else None)
            left += w
    ax.set(title=title, xlabel="outcome %", xlim=(0, 100))
    ax.title.set_fontsize(8)


def figure_panels(
    labels: list[str],
    panels: list[tuple[str, list[dict[str, float] | None]]],
    distance: tuple[str, list[float]],
    output: Path,
) -> Path:
    """Panels of stacked outcome bars (one row per label) and a last panel of distances."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels) + 1
    fig, axes = plt.subplots(
        1, n, figsize=(4 * n, 0.45 * len(labels) + 2.5), layout="constrained", sharey=True
    )
    for ax, (title, shares) in zip(axes, panels):
        draw_share_panel(ax, list(zip(labels, shares)), title)
    axes[0].set_yticks(range(len(labels)), labels)
    handles = next((ax.get_legend_handles_labels() for ax in axes if ax.patches), ([], []))
    fig.legend(*handles, loc="outside lower center", ncol=5, fontsize=8)
    axes[-1].barh(range(len(labels)), distance[1], color="tab:purple")
    axes[-1].set(title=distance[0], xlabel="pp")
    axes[-1].title.set_fontsize(8)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output


def figure_calibration(frame: pd.DataFrame, detail: pd.DataFrame, output: Path) -> Path:
    """Outcome shares of each compared agent per candidate beside the thesis, and distances."""
    order = [c for c in frame["candidate"] if c != "thesis"]
    rules_of = dict(zip(frame["candidate"], frame.get("rules", frame["candidate"])))
    labels = order + ["thesis"]
    panels = []
    for t in TARGETS:
        column: list[dict[str, float] | None] = []
        for cand in labels:
            if cand == "thesis":
                column.append(t.shares)
                continue
            no_int = {v: a for a, v in NO_INTENTION.items()}.get(cand.rsplit("/", 1)[-1])
            hit = detail[
                (detail["candidate"] == rules_of[cand])
                & (detail["agent"] == _agent(t, no_int or "dqn-true"))
                & (detail["n_cars"] == t.n_cars)
            ]
            column.append(
                None
                if hit.empty
                else {o: float(hit.iloc[0].get(f"{o}_pct", 0.0)) for o in OUTCOMES}
            )
        who = "Oracle DQN" if t.agent == ORACLE else "DQN without intention"
        title = f"{who}, {t.n_cars} car{'s' if t.n_cars > 1 else ''}\n({t.source})"
        panels.append((title, column))
    d = frame.set_index("candidate")["distance_pp"]
    distances = [d.get(c, math.nan) for c in labels]
    title = "distance to the thesis\n(mean total variation, pp)"
    return figure_panels(labels, panels, (title, distances), output)


def _build(ctx: ReportContext) -> FigureReport:
    if not candidates(ctx):
        raise TramError(
            f"experiment {ctx.experiment!r} has no calibration scenarios "
            "(cal-<candidate>-<n>car[s])",
            "pass --experiment calibrate-paperD (or calibrate-paperD-converged, round 3)",
        )
    detail = calibration_detail(ctx)
    if detail.empty:
        raise TramError(
            f"no finished evaluation runs of experiment {ctx.experiment!r} (profile {ctx.profile})",
            f"run `tram sweep {ctx.experiment}` first",
        )
    frame = calibration_frame(detail)
    # another calibration experiment (round 3: calibrate-paperD-converged) gets its own file
    stem = "calibration" + ctx.experiment.removeprefix("calibrate-paperD")
    output = figure_path(ctx, f"paperD-{stem}")
    path = figure_calibration(frame, detail, output)
    detail.to_csv(Path(path).with_name(Path(path).stem + "-detail.csv"), index=False)
    extra = {"shown": SHOWN} if "shown" in getattr(FigureReport, "__dataclass_fields__", {}) else {}
    return FigureReport(path, frame, "candidate", **extra)


CALIBRATION = register_report(
    ReportSpec(
        "D",
        "cal",
        "figure",
        "Paper D calibration (issue 9): candidate rule sets against the thesis's stated figures",
        "calibrate-paperD",
        _build,
    )
)
