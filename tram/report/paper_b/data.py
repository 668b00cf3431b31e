"""The numbers behind Paper B's Table 1, Figs. 6-7 and the episodes to converge.

A run is placed by its scenario's resolved env params (Paper B's env kind `stg_b`): the ego
controller ("mpc" or "sliding_mode", the table's "agent") and the crossing ("single", or
"double" with its d_cross). The double crossing's row pools every d_cross of the plan (the
episodes of all its evaluations: Table 1 gives one number for "Double"), and one row per
d_cross follows it.

Rates: success = successes / episodes; CTR = collisions / (collisions + timeouts) (§6: "a
CTR of 0 means that all failures are timeouts, while a CTR of 1 means that all failures are
collisions"); each with its Wilson 95 % interval over the pooled episodes (failures for the
CTR) and the sd over seeds (each seed's rate over its own episodes of those scenarios).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from sqlalchemy import select

from tram.report.curves import metrics_frame, over_seeds, train_jobs
from tram.report.registry import ReportContext
from tram.report.stats import mean_and_spread, seed_spread, wilson_interval
from tram.report.tables import _chunks
from tram.store.models import Episode

SUCCESS, COLLISION, TIMEOUT = "success", "collision", "timeout"
CONTROLLERS = {"sliding_mode": "SM", "mpc": "MPC"}
PAPER_COLUMN = "paper: value"
#: Table 1 of Paper B (and Table 6.1 of the thesis): success rate and CTR, single / double
PAPER = {
    ("SM", "single", "success %"): 96.1,
    ("SM", "double", "success %"): 90.9,
    ("MPC", "single", "success %"): 97.3,
    ("MPC", "double", "success %"): 95.2,
    ("SM", "single", "CTR %"): 72.0,
    ("SM", "double", "CTR %"): 93.0,
    ("MPC", "single", "CTR %"): 45.0,
    ("MPC", "double", "CTR %"): 76.0,
}
#: §6: "the MPC agent converges after 10^4 training episodes, while the previous SM agent
#: converges after 4 10^4" (single crossing, Fig. 6)
PAPER_CONVERGE = {"MPC": 1e4, "SM": 4e4}
CURVE_METRICS = ("success_rate", "collision_rate", "timeout_rate", "mean_return", "train_episodes")


def scenario_place(ctx: ReportContext, scenario: str) -> tuple[str, str, float]:
    """(controller label "SM" | "MPC", "single" | "double", d_cross m or nan) of a scenario."""
    spec = ctx.experiments.scenarios[scenario]
    params = ctx.env_kind(scenario).resolve(spec.params)
    controller = CONTROLLERS.get(params.get("ego_controller"), str(params.get("ego_controller")))
    if int(params.get("crossings", 1)) == 1:
        return controller, "single", math.nan
    return controller, "double", float(params["d_cross"])


def paper_b_scenarios(ctx: ReportContext, kind: str) -> list[str]:
    """The plan's scenarios of env kind stg_b with jobs of `kind`, in plan order (--scenario
    alone where given)."""
    found = [
        j.scenario
        for j in ctx.jobs
        if j.kind == kind and ctx.experiments.scenarios[j.scenario].env == "stg_b"
    ]
    found = list(dict.fromkeys(found))
    return [s for s in found if s == ctx.scenario] if ctx.scenario else found


def episodes(store, keys: Sequence[str]) -> pd.DataFrame:
    """(key, outcome, infeasible_plans) of every stored episode of the runs `keys`."""
    rows = []
    with store.session() as s:
        for chunk in _chunks(sorted(set(keys))):
            for key, outcome, values in s.execute(
                select(Episode.run_key, Episode.outcome, Episode.values).where(
                    Episode.run_key.in_(chunk)
                )
            ):
                rows.append((key, outcome, float((values or {}).get("infeasible_plans", 0.0))))
    return pd.DataFrame(rows, columns=["key", "outcome", "infeasible_plans"])


def _rate(ep: pd.DataFrame, seed_of: dict[str, int], hit: str, among: Sequence[str] | None):
    """(value %, lo %, hi %, sd over seeds %, n) of `hit` outcomes among the episodes (or only
    those whose outcome is in `among`), pooled; the sd over seeds of each seed's own rate."""
    sub = ep if among is None else ep[ep["outcome"].isin(among)]
    n, k = len(sub), int((sub["outcome"] == hit).sum())
    if n == 0:
        return (math.nan,) * 4 + (0,)
    lo, hi = wilson_interval(k, n)
    per_seed = sub.assign(seed=sub["key"].map(seed_of), hit=sub["outcome"] == hit)
    sd = seed_spread(per_seed.groupby("seed")["hit"].mean().tolist())
    return 100 * k / n, 100 * lo, 100 * hi, 100 * sd, n


def table1_frame(ctx: ReportContext) -> pd.DataFrame:
    """Table 1, long: per controller and crossing row (single; double pooled over d_cross;
    then each d_cross) the success %, CTR % and infeasible plans per episode of the final
    evaluations, with Wilson intervals, sd over seeds, seeds, n and the paper's value."""
    seed_of = {j.key: j.seed for j in ctx.jobs if j.kind == "eval"}
    groups: dict[tuple[str, str], list[str]] = {}
    for scenario in paper_b_scenarios(ctx, "eval"):
        controller, crossing, d = scenario_place(ctx, scenario)
        keys = sorted(ctx.eval_keys(scenario))
        groups.setdefault((controller, crossing), []).extend(keys)
        if crossing == "double":
            groups.setdefault((controller, f"double {d:g} m"), []).extend(keys)
    ep = episodes(ctx.store, [k for keys in groups.values() for k in keys])
    recs = []
    order = {"SM": 0, "MPC": 1}
    for (controller, crossing), keys in sorted(
        groups.items(), key=lambda kv: (order.get(kv[0][0], 2), _crossing_order(kv[0][1]))
    ):
        sub = ep[ep["key"].isin(keys)]
        seeds = len({seed_of[k] for k in sub["key"].unique()})
        per_key = sub.groupby("key")["infeasible_plans"].mean()
        plans = float(sub["infeasible_plans"].mean()) if len(sub) else math.nan
        plans_sd = seed_spread(per_key.groupby(per_key.index.map(seed_of)).mean().tolist())
        values = {
            "success %": _rate(sub, seed_of, SUCCESS, None),
            "CTR %": _rate(sub, seed_of, COLLISION, (COLLISION, TIMEOUT)),
            "infeasible / episode": (plans, math.nan, math.nan, plans_sd, len(sub)),
        }
        for metric, (value, lo, hi, sd, n) in values.items():
            recs.append(
                {
                    "agent": controller,
                    "crossing": crossing,
                    "metric": metric,
                    "value": value,
                    "lo": lo,
                    "hi": hi,
                    "sd": sd,
                    "seeds": seeds,
                    "n": int(n),
                    PAPER_COLUMN: PAPER.get((controller, crossing, metric), math.nan),
                }
            )
    return pd.DataFrame.from_records(
        recs,
        columns=[
            "agent",
            "crossing",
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


def _crossing_order(crossing: str) -> tuple[int, float]:
    if crossing == "single":
        return (0, 0.0)
    if crossing == "double":
        return (1, 0.0)
    return (2, float(crossing.split()[1]))


# --- learning curves ------------------------------------------------------------------------


def with_ctr(raw: pd.DataFrame) -> pd.DataFrame:
    """`metrics_frame` rows plus a `ctr` row per run and step: collision_rate / (collision_rate
    + timeout_rate), NaN where the evaluation had no failure."""
    if raw.empty:
        return raw
    wide = raw.pivot_table(
        index=["key", "agent", "seed", "step"], columns="name", values="value", aggfunc="mean"
    ).reset_index()
    if not {"collision_rate", "timeout_rate"} <= set(wide.columns):
        return raw
    fail = wide["collision_rate"] + wide["timeout_rate"]
    ctr = np.where(fail > 1e-12, wide["collision_rate"] / fail.where(fail > 1e-12, 1.0), np.nan)
    extra = wide[["key", "agent", "seed", "step"]].assign(name="ctr", value=ctr)
    return pd.concat([raw, extra[raw.columns]], ignore_index=True)


def curves(ctx: ReportContext, crossing: str = "single") -> tuple[pd.DataFrame, pd.DataFrame]:
    """The learning curves of the plan's trainings on the `crossing` scenarios: (per run and
    step, wide: key, controller, scenario, seed, step and the metrics with ctr; per controller,
    scenario and step: mean and sd over seeds)."""
    wides, means = [], []
    for scenario in paper_b_scenarios(ctx, "train"):
        controller, where, _d = scenario_place(ctx, scenario)
        if where != crossing:
            continue
        jobs = train_jobs(ctx, scenario)
        raw = metrics_frame(ctx.store, jobs, CURVE_METRICS)
        if raw.empty:
            continue
        raw = with_ctr(raw)
        wide = raw.pivot_table(
            index=["key", "agent", "seed", "step"], columns="name", values="value", aggfunc="mean"
        ).reset_index()
        wides.append(wide.assign(controller=controller, scenario=scenario))
        mean = over_seeds(raw, (*CURVE_METRICS, "ctr"))
        means.append(mean.assign(controller=controller, scenario=scenario))
    if not wides:
        return pd.DataFrame(), pd.DataFrame()
    return pd.concat(wides, ignore_index=True), pd.concat(means, ignore_index=True)


# --- episodes to converge ---------------------------------------------------------------------

#: the rule: smoothed over WINDOW evaluations (a trailing mean), a training has converged at
#: the first evaluation from which the smoothed success rate stays within TOLERANCE of its
#: final value (the mean of the last WINDOW evaluations' success rates)
WINDOW = 3
TOLERANCE = 0.02


def episodes_to_converge(curve: pd.DataFrame) -> float:
    """The training episodes at which one training's learning curve (step-sorted rows with
    success_rate and train_episodes) converged by the rule above; nan for an empty curve."""
    c = curve.dropna(subset=["success_rate"]).sort_values("step")
    if c.empty:
        return math.nan
    s = c["success_rate"].to_numpy(float)
    smooth = pd.Series(s).rolling(WINDOW, min_periods=1).mean().to_numpy()
    final = float(s[-WINDOW:].mean())
    off = np.abs(smooth - final) > TOLERANCE
    last_off = int(np.flatnonzero(off)[-1]) if off.any() else -1
    first = min(last_off + 1, len(s) - 1)
    return float(c["train_episodes"].to_numpy(float)[first])


def convergence_frame(ctx: ReportContext, crossing: str = "single") -> pd.DataFrame:
    """Per controller (and scenario): the episodes to converge of each training, mean and sd
    over seeds, the final smoothed success %, and the paper's value (single crossing)."""
    wide, _ = curves(ctx, crossing)
    recs = []
    if wide.empty:
        return pd.DataFrame(
            columns=[
                "agent",
                "scenario",
                "episodes",
                "sd",
                "seeds",
                "final success %",
                PAPER_COLUMN,
            ]
        )
    order = {"SM": 0, "MPC": 1}
    for (controller, scenario), g in sorted(
        wide.groupby(["controller", "scenario"]), key=lambda kv: order.get(kv[0][0], 2)
    ):
        per_run = [episodes_to_converge(r) for _k, r in g.groupby("key")]
        finals = [
            float(r.sort_values("step")["success_rate"].dropna().to_numpy()[-WINDOW:].mean())
            for _k, r in g.groupby("key")
        ]
        mean, sd = mean_and_spread(per_run)
        recs.append(
            {
                "agent": controller,
                "scenario": scenario,
                "episodes": mean,
                "sd": sd,
                "seeds": len(per_run),
                "final success %": 100 * float(np.mean(finals)),
                PAPER_COLUMN: PAPER_CONVERGE.get(controller, math.nan)
                if crossing == "single"
                else math.nan,
            }
        )
    return pd.DataFrame.from_records(recs)
