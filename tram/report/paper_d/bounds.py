"""Foresight bounds of the calibration candidates (issue 9, round 5): `tram report --figure
Dbounds [-x EXPERIMENT]`.

For every candidate rule set of an experiment (its `cal-<candidate>-<n>car[s]` scenarios) the
two policies of tram/sim/paper_d/foresight.py play the same episodes the learned agents are
evaluated on (episode seed of the experiment's first seed), in seconds and without a database:

- foresight at 4 cars beside Table 3's Oracle row: the best any Oracle can do. A converged
  Oracle DQN lands near it (quick: 99.1 % goal against foresight's 99.2 %), so a rule set
  whose foresight reaches the goal far more often than 84.5 % cannot give Table 3's Oracle;
- the pessimist (no intentions, never collides) at 1 and 4 cars beside §5.1's DQN without
  intention: what caution alone reaches, and, against foresight, what intentions are worth.

Distance: the total variation between foresight at 4 cars and Table 3's Oracle row, in pp.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from tram.errors import TramError
from tram.report.builders import figure_path
from tram.report.paper_d.calibration import (
    OUTCOMES,
    TARGETS,
    candidates,
    figure_panels,
    total_variation,
)
from tram.report.registry import FigureReport, ReportContext, ReportSpec, register_report

#: Episodes each bound plays per candidate and density (its first `eval_episodes` are those of
#: the learned agents' evaluation): 1000 gives Wilson half-widths of at most ~3 pp.
EPISODES = 1000
#: (column prefix, policy, cars, the thesis target it is shown beside)
ROWS = (
    ("fore4", "foresight", 4, "oracle4"),
    ("fore1", "foresight", 1, None),
    ("pess1", "pessimist", 1, "dqn1"),
    ("pess4", "pessimist", 4, "dqn4"),
)
SHOWN = (
    "oracle4_tv",
    "fore4_goal",
    "fore4_safe_stop",
    "pess1_goal",
    "pess1_deadlock",
    "pess4_goal",
    "pess4_safe_stop",
    "pess4_deadlock",
)


def bounds_frame(ctx: ReportContext, episodes: int) -> pd.DataFrame:
    """One row per candidate: each bound's outcome shares (%), foresight's distance to Table 3's
    Oracle row; then the thesis's row (its targets under the bound they are compared with)."""
    from tram.runner.plan import eval_seed
    from tram.sim.paper_d.foresight import outcome_shares, play
    from tram.sim.paper_d.params import IntersectionParams

    seed = eval_seed(ctx.experiments.experiment(ctx.experiment).seeds[0])
    recs = []
    for cand, by_n in candidates(ctx).items():
        rec: dict = {"candidate": cand, "episodes": episodes}
        for prefix, policy, n, _ in ROWS:
            if n not in by_n:
                continue
            env = ctx.experiments.scenarios[by_n[n]]
            params = IntersectionParams.from_dict(ctx.env_kind(by_n[n]).resolve(env.params))
            shares = outcome_shares(play(params, policy, episodes, seed=seed))
            rec.update({f"{prefix}_{o}": shares[o] for o in OUTCOMES})
        if "fore4_goal" in rec:
            ours = {o: rec[f"fore4_{o}"] for o in OUTCOMES}
            rec["oracle4_tv"] = total_variation(ours, TARGETS[0].shares)
        recs.append(rec)
    thesis: dict = {"candidate": "thesis", "episodes": 0, "oracle4_tv": 0.0}
    targets = {t.key: t for t in TARGETS}
    for prefix, _, _, target in ROWS:
        if target:
            thesis.update({f"{prefix}_{o}": targets[target].shares.get(o, 0.0) for o in OUTCOMES})
    df = pd.DataFrame.from_records(recs)
    if "oracle4_tv" in df:
        df = df.sort_values("oracle4_tv", kind="stable")
    return pd.concat([df, pd.DataFrame.from_records([thesis])], ignore_index=True)


def figure_bounds(frame: pd.DataFrame, output: Path) -> Path:
    labels = list(frame["candidate"])
    titles = {
        "fore4": "foresight, 4 cars\n(thesis: Table 3, Oracle DQN)",
        "pess1": "pessimist, 1 car\n(thesis: §5.1, DQN without intention)",
        "pess4": "pessimist, 4 cars\n(thesis: §5.1, DQN without intention)",
    }
    panels = []
    for prefix, title in titles.items():
        column = []
        for _, r in frame.iterrows():
            has = f"{prefix}_goal" in r and pd.notna(r[f"{prefix}_goal"])
            column.append({o: float(r[f"{prefix}_{o}"]) for o in OUTCOMES} if has else None)
        panels.append((title, column))
    distance = ("foresight vs Table 3's Oracle\n(total variation, pp)", list(frame["oracle4_tv"]))
    return figure_panels(labels, panels, distance, output)


def _build(ctx: ReportContext) -> FigureReport:
    if not candidates(ctx):
        raise TramError(
            f"experiment {ctx.experiment!r} has no calibration scenarios "
            "(cal-<candidate>-<n>car[s])",
            "pass --experiment calibrate-paperD-bounds (or another calibrate-paperD-*)",
        )
    frame = bounds_frame(ctx, EPISODES)
    stem = "bounds" + ctx.experiment.removeprefix("calibrate-paperD").removeprefix("-bounds")
    output = figure_path(ctx, f"paperD-{stem}")
    path = figure_bounds(frame, output)
    return FigureReport(path, frame, "candidate", shown=SHOWN)


BOUNDS = register_report(
    ReportSpec(
        "D",
        "bounds",
        "figure",
        "Paper D calibration bounds (issue 9): foresight and pessimist per candidate rule set",
        "calibrate-paperD-bounds",
        _build,
    )
)
