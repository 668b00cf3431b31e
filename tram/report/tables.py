"""Outcome tables (e.g. Paper D Tables 3 and 4) built from the runs and episodes tables, and
tables of any other numbers (`FrameTable`).

One row per (agent, profile, thresholds): episodes pooled over seeds give each rate and its
Wilson 95 % interval; per-seed rates give the spread over seeds. The paper's row, where the
thesis has one, follows ours and is labelled as the paper's.

The columns are the outcome labels of the runs' env kind (its `OutcomeSpec`, in its order);
no outcome name is spelled here. Every episode counts in a row's total: an outcome label in the
database that the spec does not know is named in the table's notes, never dropped. Extra
per-episode values (`Episode.values`) are summarised per row by `value_summaries`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import pandas as pd
from sqlalchemy import func, select

from tram.contract.agents import agent_kinds
from tram.contract.envs import OutcomeSpec, env_kinds
from tram.errors import TramError
from tram.report.stats import seed_spread, wilson_interval
from tram.store.db import Store
from tram.store.models import Episode, Run, Sweep, SweepRun


@dataclass(frozen=True)
class TableSpec:
    """What one thesis table shows: its title, default scenario, the paper's values by the
    thesis's row label, and whether it has a training-time column."""

    number: str
    title: str
    scenario: str
    paper: dict[str, dict[str, Any]]
    training_time: bool


#: The spec of tables that are a figure's points (or any frame's rows): no paper values.
POINTS = TableSpec("", "figure points", "", {}, training_time=False)


@dataclass
class Rate:
    value: float  # percent
    lo: float
    hi: float
    seed_sd: float
    n: int


@dataclass
class ValueSummary:
    """One extra per-episode value over a row's episodes (those that report it)."""

    mean: float
    seed_sd: float  # sd over runs (seeds) of the per-run mean
    n: int  # episodes that report the value
    share: Rate | None = None  # for a 0/1 value: percent of episodes where it is 1 (Wilson)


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
    values: dict[str, ValueSummary] = field(default_factory=dict)
    #: thresholds resolved when the runs ran (c_v_safe = "auto"): name -> one value per run
    resolved: dict[str, list[float]] = field(default_factory=dict)


@dataclass
class OutcomeTable:
    spec: TableSpec
    scenario: str
    rows: list[Row] = field(default_factory=list)
    #: column labels, the env kind's outcome labels in its order
    outcomes: tuple[str, ...] = ()
    #: labels found in the database that the env kind's spec does not know: episodes
    unknown: dict[str, int] = field(default_factory=dict)
    experiment: str | None = None

    @property
    def notes(self) -> list[str]:
        return [
            f"unknown outcome {label!r}: {n} episodes (in the totals, in no column)"
            for label, n in sorted(self.unknown.items())
        ]


@dataclass
class FrameTable:
    """A table that is not outcome rates (e.g. mean return or regret with its spread over
    seeds): any frame, one line per row, its columns in the frame's order. `paper` holds the
    paper's values, where the thesis gives any: a frame of the same columns (or some of them),
    whose rows follow ours labelled as the paper's (after our last row with the same first
    column, else at the end). A `--table` builder may return it instead of an `OutcomeTable`;
    `tram.report.render` renders both in every format."""

    title: str
    frame: pd.DataFrame
    notes: tuple[str, ...] = ()
    paper: pd.DataFrame | None = None


def rate_columns(rates: dict[str, Rate], seed_sd: bool = False) -> dict[str, float]:
    """A frame's columns of outcome rates, in the rates' order: `<label>_pct`, `<label>_lo`,
    `<label>_hi` (the Wilson interval) and, with `seed_sd`, `<label>_seed_sd`."""
    out: dict[str, float] = {}
    for o, r in rates.items():
        out.update({f"{o}_pct": r.value, f"{o}_lo": r.lo, f"{o}_hi": r.hi})
        if seed_sd:
            out[f"{o}_seed_sd"] = r.seed_sd
    return out


def _chunks(items: list, n: int = 500):
    for i in range(0, len(items), n):
        yield items[i : i + n]


def _episode_counts(store: Store, scenario: str, run_keys: Iterable[str] | None) -> pd.DataFrame:
    cols = [
        "key",
        "agent",
        "agent_kind",
        "seed",
        "thresholds",
        "depends_on",
        "code_version",
        "code_dirty",
        "outcome",
        "n",
        "success_time_sum",
    ]
    base = (
        select(
            Run.key,
            Run.agent,
            Run.agent_kind,
            Run.seed,
            Run.thresholds,
            Run.depends_on,
            Run.code_version,
            Run.code_dirty,
            Episode.outcome,
            func.count(Episode.id).label("n"),
            func.sum(Episode.success_time_s).label("success_time_sum"),
        )
        .join(Episode, Episode.run_key == Run.key)
        .where(Run.kind == "eval", Run.status == "done", Run.scenario == scenario)
        .group_by(Run.key, Episode.outcome)
    )
    with store.session() as s:
        if run_keys is None:
            rows = s.execute(base).all()
        else:
            rows = [
                r
                for chunk in _chunks(sorted(set(run_keys)))
                for r in s.execute(base.where(Run.key.in_(chunk))).all()
            ]
        df = pd.DataFrame(rows, columns=cols)
        if df.empty:
            return df
        keys = df["key"].unique().tolist()
        # The profile of a run is that of the latest sweep that planned it.
        prof = pd.DataFrame(
            [
                r
                for chunk in _chunks(keys)
                for r in s.execute(
                    select(SweepRun.run_key, Sweep.profile, Sweep.created_at)
                    .join(Sweep, Sweep.id == SweepRun.sweep_id)
                    .where(SweepRun.run_key.in_(chunk))
                ).all()
            ],
            columns=["key", "profile", "created_at"],
        )
        prof = prof.sort_values("created_at").groupby("key").tail(1)[["key", "profile"]]
        train_keys = df["depends_on"].dropna().unique().tolist()
        train = {
            k: v
            for chunk in _chunks(train_keys)
            for k, v in s.execute(select(Run.key, Run.wall_time_s).where(Run.key.in_(chunk))).all()
        }
    df = df.merge(prof, on="key", how="left")
    df["profile"] = df["profile"].fillna("?")
    df["train_wall_s"] = df["depends_on"].map(train)
    df["thresholds_json"] = df["thresholds"].map(lambda t: json.dumps(t or {}, sort_keys=True))
    return df


def outcome_spec_of_runs(store: Store, keys: Iterable[str]) -> OutcomeSpec:
    """The OutcomeSpec of the env kind the runs were evaluated on (one kind per table)."""
    with store.session() as s:
        configs = [
            c
            for chunk in _chunks(sorted(set(keys)))
            for c in s.scalars(select(Run.config).where(Run.key.in_(chunk)))
        ]
    kinds = {(c or {}).get("env", {}).get("kind") for c in configs}
    if len(kinds) != 1 or None in kinds:
        raise TramError(
            f"the runs of one table were evaluated on env kinds {sorted(map(str, kinds))}",
            "pick one scenario (--scenario) whose runs share an env kind",
        )
    (name,) = kinds
    if name not in env_kinds():
        raise TramError(
            f"the runs were evaluated on env kind {name!r}, which this tram does not know",
            f"known: {', '.join(env_kinds())}",
        )
    return env_kinds()[name].outcomes


def _episode_values(store: Store, keys: list[str]) -> pd.DataFrame:
    """(key, name, value) for every extra per-episode value the runs' episodes carry."""
    recs = []
    with store.session() as s:
        for chunk in _chunks(keys):
            for key, values in s.execute(
                select(Episode.run_key, Episode.values).where(
                    Episode.run_key.in_(chunk), Episode.values.is_not(None)
                )
            ):
                recs += [(key, name, v) for name, v in (values or {}).items() if v is not None]
    return pd.DataFrame(recs, columns=["key", "name", "value"], dtype=object)


def resolved_thresholds(store: Store, seed_of: dict[str, int]) -> dict[str, list[float]]:
    """What the runs' auto thresholds resolved to (their summaries), one value per run in seed
    order: name -> values (empty for runs with fixed thresholds)."""
    with store.session() as s:
        summaries = dict(
            r
            for chunk in _chunks(sorted(seed_of))
            for r in s.execute(select(Run.key, Run.summary).where(Run.key.in_(chunk))).all()
        )
    out: dict[str, list[float]] = {}
    for key in sorted(seed_of, key=lambda k: (seed_of[k], k)):
        for name, v in ((summaries.get(key) or {}).get("resolved_thresholds") or {}).items():
            out.setdefault(name, []).append(float(v))
    return out


def value_summaries(frame: pd.DataFrame) -> dict[str, ValueSummary]:
    """Per value name: the mean over episodes (NaN excluded), its sd over runs, and for a 0/1
    value the share of episodes where it is 1 with its Wilson interval and sd over runs."""
    out: dict[str, ValueSummary] = {}
    if frame.empty:
        return out
    frame = frame.assign(value=pd.to_numeric(frame["value"], errors="coerce")).dropna()
    for name, g in frame.groupby("name"):
        per_run = g.groupby("key")["value"].mean()
        summary = ValueSummary(float(g["value"].mean()), seed_spread(per_run.tolist()), len(g))
        if g["value"].isin((0.0, 1.0)).all():
            k = int(g["value"].sum())
            lo, hi = wilson_interval(k, len(g))
            summary.share = Rate(
                100 * k / len(g), 100 * lo, 100 * hi, 100 * seed_spread(per_run.tolist()), len(g)
            )
        out[str(name)] = summary
    return out


def build_outcome_table(
    store: Store,
    spec: TableSpec,
    scenario: str | None = None,
    profile: str | None = None,
    agents: list[str] | None = None,
    paper_labels: dict[str, str] | None = None,
    run_keys: Iterable[str] | None = None,
    outcomes: OutcomeSpec | None = None,
    experiment: str | None = None,
) -> OutcomeTable:
    """The table of the finished evaluation runs on `scenario`.

    With `run_keys` (the eval keys of one experiment's plan) only those runs make rows, and
    `profile` is the plan's profile, shown as the rows' profile; without, every run on the
    scenario counts and `profile` filters by the latest sweep that planned each run.
    `outcomes` defaults to the OutcomeSpec of the runs' env kind.
    """
    scenario = scenario or spec.scenario
    table = OutcomeTable(spec=spec, scenario=scenario, experiment=experiment)
    df = _episode_counts(store, scenario, run_keys)
    if df.empty:
        return table
    if run_keys is not None and profile:
        df = df.assign(profile=profile)
    elif profile:
        df = df[df["profile"] == profile]
    if agents:
        df = df[df["agent"].isin(agents)]
    if df.empty:
        return table
    outcomes = outcomes or outcome_spec_of_runs(store, df["key"].unique())
    table.outcomes = outcomes.labels
    unknown = df[~df["outcome"].isin(outcomes.labels)]
    table.unknown = {str(o): int(n) for o, n in unknown.groupby("outcome")["n"].sum().items()}
    values = _episode_values(store, df["key"].unique().tolist())
    paper_labels = paper_labels or {}
    for (agent, prof, thr), g in df.groupby(["agent", "profile", "thresholds_json"], sort=False):
        per_run = g.pivot_table(
            index="key", columns="outcome", values="n", aggfunc="sum", fill_value=0
        )
        n_run = per_run.sum(axis=1)  # every episode, known outcome or not
        total = int(n_run.sum())
        rates = {}
        for o in outcomes.labels:
            counts = per_run[o] if o in per_run else pd.Series(0, index=per_run.index)
            k = int(counts.sum())
            lo, hi = wilson_interval(k, total)
            rates[o] = Rate(
                100 * k / total,
                100 * lo,
                100 * hi,
                100 * seed_spread((counts / n_run).tolist()),
                total,
            )
        succ = g[g["outcome"].isin(outcomes.success)]
        n_succ = succ.groupby("key")["n"].sum()
        t_succ = succ.groupby("key")["success_time_sum"].sum()
        st = float(t_succ.sum() / n_succ.sum()) if n_succ.sum() else math.nan
        st_sd = seed_spread((t_succ / n_succ).tolist()) if len(n_succ) else math.nan
        # Training time belongs to agents that train; QMDP and QMDP-IE reuse the Oracle's
        # weights and, as in the thesis, have none of their own.
        kind = agent_kinds().get(g["agent_kind"].iloc[0])
        train_s = (
            g.drop_duplicates("key")["train_wall_s"].dropna()
            if kind is not None and kind.trainable
            else pd.Series(dtype=float)
        )
        label = paper_labels.get(agent)
        paper = spec.paper.get(label) if label else None
        if paper and paper.get("thresholds") not in (None, json.loads(thr)):
            paper = None  # the paper's value holds at its own thresholds only
        keys = sorted(g["key"].unique())
        table.rows.append(
            Row(
                agent=agent,
                profile=prof,
                thresholds=json.loads(thr),
                seeds=int(g["seed"].nunique()),
                episodes=total,
                rates=rates,
                success_time=st,
                success_time_sd=st_sd,
                training_time_h=float(train_s.mean() / 3600) if len(train_s) else None,
                run_keys=keys,
                code_versions=sorted(
                    {
                        (c or "unknown")[:10] + ("+dirty" if d else "")
                        for c, d in zip(g["code_version"], g["code_dirty"])
                    }
                ),
                paper=paper,
                paper_label=label,
                values=value_summaries(values[values["key"].isin(keys)]),
                resolved=resolved_thresholds(
                    store, dict(zip(g["key"], g["seed"].astype(int), strict=False))
                )
                if thr != "{}"
                else {},
            )
        )
    table.rows.sort(key=lambda r: (r.agent, r.profile, sorted(r.thresholds.items())))
    return table
