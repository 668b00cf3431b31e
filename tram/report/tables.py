"""Outcome tables (Paper D Tables 3 and 4) built from the runs and episodes tables.

One row per (agent, profile, thresholds): episodes pooled over seeds give each rate and its
Wilson 95 % interval; per-seed rates give the spread over seeds. The paper's row, where the
thesis has one, follows ours and is labelled as the paper's.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import pandas as pd
from sqlalchemy import func, select

from tram.agents.registry import agent_kinds
from tram.report.paper_values import PAPER_D_TABLE_3, PAPER_D_TABLE_4
from tram.report.stats import seed_spread, wilson_interval
from tram.store.db import Store
from tram.store.models import Episode, Run, Sweep, SweepRun

OUTCOMES = ("goal", "safe_stop", "collision", "deadlock", "timeout")
SUCCESS = ("goal", "safe_stop")  # Paper D §5: a success state is the goal or a safe stop


@dataclass(frozen=True)
class TableSpec:
    number: str
    title: str
    scenario: str
    paper: dict[str, dict[str, Any]]
    training_time: bool


TABLES: dict[str, TableSpec] = {
    "3": TableSpec("3", "Paper D Table 3: result summary for the 4-car scenario",
                   "paperD-4cars", PAPER_D_TABLE_3, training_time=True),
    "4": TableSpec("4", "Paper D Table 4: results with an overtake agent (no retraining)",
                   "paperD-overtake", PAPER_D_TABLE_4, training_time=False),
}


@dataclass
class Rate:
    value: float  # percent
    lo: float
    hi: float
    seed_sd: float
    n: int


@dataclass
class Row:
    agent: str
    profile: str
    thresholds: dict[str, float]
    seeds: int
    episodes: int
    rates: dict[str, Rate]
    success_time: float
    success_time_sd: float
    training_time_h: float | None
    run_keys: list[str]
    code_versions: list[str]
    paper: dict[str, Any] | None = None
    paper_label: str | None = None


@dataclass
class OutcomeTable:
    spec: TableSpec
    scenario: str
    rows: list[Row] = field(default_factory=list)


def _episode_counts(store: Store, scenario: str) -> pd.DataFrame:
    with store.session() as s:
        q = (select(Run.key, Run.agent, Run.agent_kind, Run.seed, Run.thresholds, Run.depends_on,
                    Run.code_version, Run.code_dirty, Episode.outcome,
                    func.count(Episode.id).label("n"),
                    func.sum(Episode.success_time_s).label("success_time_sum"))
             .join(Episode, Episode.run_key == Run.key)
             .where(Run.kind == "eval", Run.status == "done", Run.scenario == scenario)
             .group_by(Run.key, Episode.outcome))
        df = pd.DataFrame(s.execute(q).all(), columns=[
            "key", "agent", "agent_kind", "seed", "thresholds", "depends_on", "code_version", "code_dirty",
            "outcome", "n", "success_time_sum"])
        if df.empty:
            return df
        # The profile of a run is that of the latest sweep that planned it.
        prof = pd.DataFrame(s.execute(
            select(SweepRun.run_key, Sweep.profile, Sweep.created_at)
            .join(Sweep, Sweep.id == SweepRun.sweep_id)
            .where(SweepRun.run_key.in_(df["key"].unique().tolist()))).all(),
            columns=["key", "profile", "created_at"])
        prof = prof.sort_values("created_at").groupby("key").tail(1)[["key", "profile"]]
        train_keys = [k for k in df["depends_on"].dropna().unique()]
        train = dict(s.execute(select(Run.key, Run.wall_time_s)
                               .where(Run.key.in_(train_keys))).all()) if train_keys else {}
    df = df.merge(prof, on="key", how="left")
    df["profile"] = df["profile"].fillna("?")
    df["train_wall_s"] = df["depends_on"].map(train)
    df["thresholds_json"] = df["thresholds"].map(lambda t: json.dumps(t or {}, sort_keys=True))
    return df


def build_outcome_table(store: Store, spec: TableSpec, scenario: str | None = None,
                        profile: str | None = None, agents: list[str] | None = None,
                        paper_labels: dict[str, str] | None = None) -> OutcomeTable:
    scenario = scenario or spec.scenario
    table = OutcomeTable(spec=spec, scenario=scenario)
    df = _episode_counts(store, scenario)
    if df.empty:
        return table
    if profile:
        df = df[df["profile"] == profile]
    if agents:
        df = df[df["agent"].isin(agents)]
    paper_labels = paper_labels or {}
    for (agent, prof, thr), g in df.groupby(["agent", "profile", "thresholds_json"], sort=False):
        per_run = g.pivot_table(index="key", columns="outcome", values="n", aggfunc="sum",
                                fill_value=0)
        for o in OUTCOMES:
            if o not in per_run:
                per_run[o] = 0
        n_run = per_run[list(OUTCOMES)].sum(axis=1)
        total = int(n_run.sum())
        rates = {}
        for o in OUTCOMES:
            k = int(per_run[o].sum())
            lo, hi = wilson_interval(k, total)
            rates[o] = Rate(100 * k / total, 100 * lo, 100 * hi,
                            100 * seed_spread((per_run[o] / n_run).tolist()), total)
        succ = g[g["outcome"].isin(SUCCESS)]
        n_succ = succ.groupby("key")["n"].sum()
        t_succ = succ.groupby("key")["success_time_sum"].sum()
        st = float(t_succ.sum() / n_succ.sum()) if n_succ.sum() else math.nan
        st_sd = seed_spread((t_succ / n_succ).tolist()) if len(n_succ) else math.nan
        # Training time belongs to agents that train; QMDP and QMDP-IE reuse the Oracle's
        # weights and, as in the thesis, have none of their own.
        kind = agent_kinds().get(g["agent_kind"].iloc[0])
        train_s = (g.drop_duplicates("key")["train_wall_s"].dropna()
                   if kind is not None and kind.trainable else pd.Series(dtype=float))
        label = paper_labels.get(agent)
        paper = spec.paper.get(label) if label else None
        if paper and paper.get("thresholds") not in (None, json.loads(thr)):
            paper = None  # the paper's value holds at its own thresholds only
        table.rows.append(Row(
            agent=agent, profile=prof, thresholds=json.loads(thr),
            seeds=int(g["seed"].nunique()), episodes=total, rates=rates, success_time=st,
            success_time_sd=st_sd,
            training_time_h=float(train_s.mean() / 3600) if len(train_s) else None,
            run_keys=sorted(g["key"].unique()),
            code_versions=sorted({(c or "unknown")[:10] + ("+dirty" if d else "")
                                  for c, d in zip(g["code_version"], g["code_dirty"])}),
            paper=paper, paper_label=label))
    table.rows.sort(key=lambda r: (r.agent, r.profile, sorted(r.thresholds.items())))
    return table
