"""The numbers behind Paper A's results table and learning-curve figures.

Paper A §7 measures a training by three metrics: the success rate, the average episodic reward
and the collision-to-timeout ratio, CTR = collisions / failures (failures: every episode that
is not a success, here collisions and timeouts), and from them the collision rate. The results
table reads them from the plan's final evaluation runs (every episode stored: rates pooled
over seeds with Wilson intervals, spread over seeds) and, for the thesis's "best policy"
values, from each training's learning curve: the greedy evaluation every `eval_every` env
steps on `eval_episodes` fixed episodes (tram.agents.dqn.train), whose rates and mean return
the training run stores as metrics, with the count of training episodes so far.

Learning curves are per agent and step: the mean and sd over seeds of each metric
(`tram.report.curves.over_seeds`); a seed's CTR at an evaluation without a failure is
undefined (NaN) and leaves that mean.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
from sqlalchemy import func, select

from tram.report.curves import metrics_frame, over_seeds, train_jobs
from tram.report.registry import ReportContext
from tram.report.stats import mean_and_spread, seed_spread, wilson_interval
from tram.report.tables import POINTS, _chunks, build_outcome_table
from tram.store.models import Episode

SUCCESS, COLLISION, TIMEOUT = "success", "collision", "timeout"

#: the training metrics a learning curve reads (tram.agents.dqn.train.outcome_metrics)
CURVE_METRICS = ("success_rate", "collision_rate", "timeout_rate", "mean_return", "train_episodes")
#: with the CTR derived from them per seed and evaluation
CURVE_COLUMNS = (*CURVE_METRICS, "ctr")

#: The rows of the results table per agent and scenario, in order: (metric, what it is).
METRICS = (
    ("success %", "final evaluation: successes over episodes"),
    ("collision %", "final evaluation: collisions over episodes"),
    ("timeout %", "final evaluation: timeouts over episodes"),
    ("CTR %", "final evaluation: collisions over failures (collisions and timeouts)"),
    ("return", "final evaluation: average episodic reward"),
    ("best success %", "learning curve: each training's highest success rate"),
    ("best CTR %", "learning curve: the CTR of that evaluation"),
    ("best return", "learning curve: the mean return of that evaluation"),
)

#: The thesis's values (Paper A §7), by paper label and metric. "success %", "collision %":
#: where the trend lines of Fig. 6 converge ("a success rate of around 97.2 % and a 0.85 %
#: collision rate ... 87.5 % and ... 1.75 % for DQN"); "best ...": the best policy of a
#: training (Figs. 4-5: "the best policy had a success rate of 99 %, average episodic reward
#: 0.8 and collision to timeout ratio at 40 %"; without replay "the highest success rate was
#: 53 %, ... -0.1 ... 90 %"; without dropout "58 %, ... -0.7 ... 90 %"). Fig. 7 states none.
PAPER = {
    "DRQN": {
        "success %": 97.2,
        "collision %": 0.85,
        "best success %": 99.0,
        "best CTR %": 40.0,
        "best return": 0.8,
    },
    "DQN": {"success %": 87.5, "collision %": 1.75},
    "DRQN, no replay": {"best success %": 53.0, "best CTR %": 90.0, "best return": -0.1},
    "DRQN, no dropout": {"best success %": 58.0, "best CTR %": 90.0, "best return": -0.7},
}
#: the column of the thesis's values (never ours)
PAPER_COLUMN = "paper: value"


def plan_scenarios(ctx: ReportContext, kind: str = "eval") -> list[str]:
    """The plan's scenarios with jobs of `kind`, in plan order (the experiment's, then its
    includes'); `--scenario` alone where given."""
    found = list(dict.fromkeys(j.scenario for j in ctx.jobs if j.kind == kind))
    return [s for s in found if s == ctx.scenario] if ctx.scenario else found


def plan_agents(ctx: ReportContext) -> list[str]:
    """The plan's agents in plan order (the experiment's order, then its includes')."""
    return list(dict.fromkeys(j.agent for j in ctx.jobs))


def label_of(ctx: ReportContext, agent: str) -> str:
    return ctx.paper_labels.get(agent, agent)


# --- episodes of evaluation runs ------------------------------------------------------------


def episode_stats(store, keys: Iterable[str]) -> pd.DataFrame:
    """(key, outcome, n, return_sum) of the runs' stored episodes."""
    rows = []
    with store.session() as s:
        for chunk in _chunks(sorted(set(keys))):
            rows += s.execute(
                select(
                    Episode.run_key,
                    Episode.outcome,
                    func.count(Episode.id),
                    func.sum(Episode.episode_return),
                )
                .where(Episode.run_key.in_(chunk))
                .group_by(Episode.run_key, Episode.outcome)
            ).all()
    return pd.DataFrame(rows, columns=["key", "outcome", "n", "return_sum"])


def ctr_of(stats: pd.DataFrame, success: Sequence[str]) -> tuple[float, float, float, float, int]:
    """(CTR %, Wilson lo %, hi %, sd over runs %, failures) of the runs in `stats`: their
    collisions over their failures, pooled; the sd over the runs that have a failure."""
    failed = stats[~stats["outcome"].isin(success)]
    per_run = failed.groupby("key")["n"].sum()
    coll = failed[failed["outcome"] == COLLISION].groupby("key")["n"].sum()
    n, k = int(per_run.sum()), int(coll.sum())
    if n == 0:
        return math.nan, math.nan, math.nan, math.nan, 0
    lo, hi = wilson_interval(k, n)
    ratios = (coll.reindex(per_run.index, fill_value=0) / per_run).tolist()
    return 100 * k / n, 100 * lo, 100 * hi, 100 * seed_spread(ratios), n


def mean_return_of(stats: pd.DataFrame) -> tuple[float, float]:
    """(mean episodic return over every episode, sd over runs of each run's mean)."""
    per_run = stats.groupby("key")[["return_sum", "n"]].sum()
    if per_run.empty:
        return math.nan, math.nan
    mean = float(per_run["return_sum"].sum() / per_run["n"].sum())
    return mean, seed_spread((per_run["return_sum"] / per_run["n"]).tolist())


# --- the best evaluation of each training ---------------------------------------------------


def best_evaluations(store, jobs: dict) -> pd.DataFrame:
    """Per finished training run of `jobs`: its learning curve's best evaluation (the first
    with the highest success rate) as (key, agent, seed, step, success_rate, ctr,
    mean_return)."""
    raw = metrics_frame(store, jobs, CURVE_METRICS)
    if raw.empty:
        return pd.DataFrame(
            columns=["key", "agent", "seed", "step", "success_rate", "ctr", "mean_return"]
        )
    wide = with_ctr(raw).pivot_table(
        index=["key", "agent", "seed", "step"], columns="name", values="value", aggfunc="mean"
    )
    wide = wide.reset_index().sort_values(["key", "step"]).dropna(subset=["success_rate"])
    best = wide.loc[wide.groupby("key")["success_rate"].idxmax()]
    return best[["key", "agent", "seed", "step", "success_rate", "ctr", "mean_return"]]


def with_ctr(raw: pd.DataFrame) -> pd.DataFrame:
    """`metrics_frame` rows plus a `ctr` row per run and step: collision_rate / (1 -
    success_rate) (NaN where the evaluation had no failure)."""
    if raw.empty:
        return raw
    wide = raw.pivot_table(
        index=["key", "agent", "seed", "step"], columns="name", values="value", aggfunc="mean"
    ).reset_index()
    if not {"success_rate", "collision_rate"} <= set(wide.columns):
        return raw
    fail = 1.0 - wide["success_rate"]
    ctr = np.where(fail > 1e-12, wide["collision_rate"] / fail.where(fail > 1e-12, 1.0), np.nan)
    extra = wide[["key", "agent", "seed", "step"]].assign(name="ctr", value=ctr)
    return pd.concat([raw, extra[raw.columns]], ignore_index=True)


# --- the results table ----------------------------------------------------------------------


def row_values(row, stats: pd.DataFrame, best: pd.DataFrame, env_kind) -> dict[str, tuple]:
    """metric -> (value, Wilson lo, hi, sd over seeds, n) of one agent on one scenario: its
    outcome-table `row`, its runs' `episode_stats` and its trainings' `best_evaluations`."""

    def rate(label: str) -> tuple:
        r = row.rates.get(label)
        if r is None:
            return (math.nan,) * 4 + (row.episodes,)
        return (r.value, r.lo, r.hi, r.seed_sd, row.episodes)

    def over_trainings(col: str, factor: float) -> tuple:
        mean, sd = mean_and_spread(best[col].tolist())
        return (factor * mean, math.nan, math.nan, factor * sd, len(best))

    ctr, ctr_lo, ctr_hi, ctr_sd, failures = ctr_of(stats, env_kind.outcomes.success)
    ret, ret_sd = mean_return_of(stats)
    return {
        "success %": rate(SUCCESS),
        "collision %": rate(COLLISION),
        "timeout %": rate(TIMEOUT),
        "CTR %": (ctr, ctr_lo, ctr_hi, ctr_sd, failures),
        "return": (ret, math.nan, math.nan, ret_sd, row.episodes),
        "best success %": over_trainings("success_rate", 100.0),
        "best CTR %": over_trainings("ctr", 100.0),
        "best return": over_trainings("mean_return", 1.0),
    }


def results_frame(ctx: ReportContext, scenarios: Sequence[str]) -> pd.DataFrame:
    """The results table, long: per scenario and agent of the plan's finished evaluations one
    row per metric of `METRICS` (scenario, agent's paper label, metric, value, Wilson 95 %
    interval lo-hi where the metric is a proportion of episodes, sd over seeds, seeds, n: the
    episodes, failures or trainings it is over) and the thesis's value in `paper: value`."""
    agents = plan_agents(ctx)
    weights = {j.key: j.depends_on for j in ctx.jobs if j.kind == "eval"}
    trains = {j.key: j for j in ctx.jobs if j.kind == "train"}
    recs = []
    for scenario in scenarios:
        env_kind = ctx.env_kind(scenario)
        table = build_outcome_table(
            ctx.store,
            POINTS,
            scenario=scenario,
            profile=ctx.profile,
            run_keys=ctx.eval_keys(scenario),
            outcomes=env_kind.outcomes,
        )
        rows = sorted(
            table.rows, key=lambda r: agents.index(r.agent) if r.agent in agents else len(agents)
        )
        for row in rows:
            stats = episode_stats(ctx.store, row.run_keys)
            used = {weights[k]: trains[weights[k]] for k in row.run_keys if weights.get(k)}
            values = row_values(row, stats, best_evaluations(ctx.store, used), env_kind)
            label = label_of(ctx, row.agent)
            paper = PAPER.get(label, {})
            for metric, _what in METRICS:
                value, lo, hi, sd, n = values[metric]
                recs.append(
                    {
                        "scenario": scenario,
                        "agent": label,
                        "metric": metric,
                        "value": value,
                        "lo": lo,
                        "hi": hi,
                        "sd": sd,
                        "seeds": row.seeds,
                        "n": int(n),
                        PAPER_COLUMN: paper.get(metric, math.nan),
                    }
                )
    return pd.DataFrame.from_records(
        recs,
        columns=[
            "scenario",
            "agent",
            "metric",
            "value",
            "lo",
            "hi",
            "sd",
            "seeds",
            "n",
            PAPER_COLUMN,
        ],
    )


# --- learning curves ------------------------------------------------------------------------


def curves_frame(ctx: ReportContext, agents: Sequence[str], scenarios: Sequence[str]):
    """Per scenario, agent and evaluation step: the mean and sd over seeds of every curve
    metric and of the CTR (`over_seeds`), with the agent's paper label; agents in `agents`'
    order."""
    frames = []
    for scenario in scenarios:
        jobs = train_jobs(ctx, scenario, list(agents))
        raw = metrics_frame(ctx.store, jobs, CURVE_METRICS)
        if raw.empty:
            continue
        df = over_seeds(with_ctr(raw), CURVE_COLUMNS)
        df.insert(0, "scenario", scenario)
        df.insert(2, "label", df["agent"].map(lambda a: label_of(ctx, a)))
        frames.append(df)
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    order = {a: i for i, a in enumerate(agents)}
    where = {s: i for i, s in enumerate(scenarios)}
    df = df.assign(_s=df["scenario"].map(where), _a=df["agent"].map(order))
    return df.sort_values(["_s", "_a", "step"]).drop(columns=["_s", "_a"]).reset_index(drop=True)
