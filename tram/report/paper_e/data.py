"""The numbers behind Paper E's figures and tables.

Every Paper E learner run is an online training job (`kind == "train"`) on a target scenario
`paperE-<env>-<setting>`: seed s is novel task s. Its metrics (`tram.report.curves`) are the
cumulative reward and regret at every `log_every` env steps and at the end; its summary holds
the diagnostics (weights, realisability gap, estimation error, KL to the best proxy, the E.9
check) and the drawn target. Source fits (`source-model` on `paperE-chain-p001`, ...) are not
on a target scenario and never enter a report.

The statistics are over tasks (seeds): the mean and the standard error sd / sqrt(n) (sample sd,
ddof = 1; NaN for one task). The transfer table's rules (`transfer_quantities`) apply to one
task's cumulative-reward curve, the origin (step 0, reward 0) prepended; differences to PSRL
are paired by task.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd
from sqlalchemy import select

from tram.report.curves import metrics_frame
from tram.report.tables import _chunks
from tram.store.models import Run

#: environment key (as in the scenario names) -> the thesis's name, in the thesis's order
ENVS = {
    "chain": "Chain",
    "lqr21": "dm_LQR_2_1",
    "lqr62": "dm_LQR_6_2",
    "cartpole": "CartPole",
}
#: setting key (as in the scenario names) -> its label
SETTINGS = {"realisable": "realisable", "nonrealisable": "non-realisable"}
PREFIX = "paperE"

MLEMTRL, META, PSRL = "mlemtrl", "meta-mlemtrl", "psrl"
LEARNERS = (MLEMTRL, META, PSRL)
TRANSFER = (MLEMTRL, META)
CURVES = ("cumulative_reward", "cumulative_regret")

# The transfer table's rules (Table 1): fractions of the run's steps.
JUMPSTART_FRACTION = 0.1  # the first 10 % of the steps
ASYMPTOTE_FRACTION = 0.2  # the last 20 % of the steps
LEARNED_FRACTION = 0.95  # 95 % of the way from the first interval's rate to the asymptote


def scenario_name(env: str, setting: str) -> str:
    return f"{PREFIX}-{env}-{setting}"


def parse_scenario(scenario: str) -> tuple[str, str] | None:
    """`paperE-chain-realisable` -> ("chain", "realisable"); None for any other scenario (a
    source task)."""
    parts = scenario.split("-")
    if len(parts) != 3 or parts[0] != PREFIX or parts[1] not in ENVS or parts[2] not in SETTINGS:
        return None
    return parts[1], parts[2]


def learner_jobs(
    jobs: Iterable[Any], agents: Sequence[str] | None = None, envs: Sequence[str] | None = None
) -> dict[str, Any]:
    """The plan's training jobs on target scenarios (key -> Job), of `agents` and `envs`."""
    out = {}
    for j in jobs:
        where = parse_scenario(j.scenario) if j.kind == "train" else None
        if where is None or (agents is not None and j.agent not in agents):
            continue
        if envs is not None and where[0] not in envs:
            continue
        out[j.key] = j
    return out


def prior_p(job: Any) -> float:
    """Meta-MLEMTRL's prior p of a job (its resolved train config); MLEMTRL is p = 1."""
    if job.agent_kind == "mlemtrl":
        return 1.0
    return float(job.config["agent"]["train"]["prior_p"])


def _with_place(df: pd.DataFrame, jobs: dict[str, Any]) -> pd.DataFrame:
    where = {k: parse_scenario(j.scenario) for k, j in jobs.items()}
    env = df["key"].map(lambda k: ENVS[where[k][0]])
    setting = df["key"].map(lambda k: SETTINGS[where[k][1]])
    return df.assign(env=env, setting=setting)


def curve_frame(store, jobs: dict[str, Any]) -> pd.DataFrame:
    """(env, setting, agent, seed, key, step, cumulative_reward, cumulative_regret): one line
    per finished run and logged step (env labels as in the thesis)."""
    cols = ["env", "setting", "agent", "seed", "key", "step", *CURVES]
    raw = metrics_frame(store, jobs, CURVES) if jobs else pd.DataFrame()
    if raw.empty:
        return pd.DataFrame(columns=cols)
    wide = raw.pivot_table(
        index=["key", "agent", "seed", "step"], columns="name", values="value", aggfunc="mean"
    ).reset_index()
    wide.columns.name = None
    for c in CURVES:
        if c not in wide:
            wide[c] = math.nan
    wide = _with_place(wide, jobs)
    wide["seed"] = wide["seed"].astype(int)
    wide["step"] = wide["step"].astype(int)
    return wide[cols].sort_values(["env", "setting", "agent", "seed", "step"], ignore_index=True)


def final_values(curves: pd.DataFrame) -> pd.DataFrame:
    """Each run's last logged line (its final cumulative reward and regret)."""
    return curves.sort_values("step").groupby("key", sort=False).tail(1).reset_index(drop=True)


def run_summaries(store, jobs: dict[str, Any]) -> dict[str, dict]:
    """key -> summary of the finished runs among `jobs`."""
    out: dict[str, dict] = {}
    with store.session() as s:
        for chunk in _chunks(sorted(jobs)):
            for key, summary in s.execute(
                select(Run.key, Run.summary).where(Run.key.in_(chunk), Run.status == "done")
            ).all():
                out[key] = summary or {}
    return out


# --- statistics over tasks -------------------------------------------------------------------


def standard_error(values: Iterable[float]) -> float:
    """sd / sqrt(n) of the values that are not NaN (sample sd, ddof = 1); NaN for n < 2."""
    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    if v.size < 2:
        return math.nan
    return float(v.std(ddof=1) / math.sqrt(v.size))


def mean_se(values: Iterable[float]) -> tuple[float, float, int]:
    """(mean, standard error, n) of the values that are not NaN."""
    v = [float(x) for x in values if x is not None and not math.isnan(float(x))]
    if not v:
        return math.nan, math.nan, 0
    return float(np.mean(v)), standard_error(v), len(v)


def over_tasks(df: pd.DataFrame, by: Sequence[str], value: str) -> pd.DataFrame:
    """Per group of `by`: mean, se and n over the rows (tasks) of `value`."""
    recs = []
    for keys, g in df.groupby(list(by), sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        m, se, n = mean_se(g[value].tolist())
        recs.append({**dict(zip(by, keys, strict=True)), "mean": m, "se": se, "n": n})
    return pd.DataFrame(recs, columns=[*by, "mean", "se", "n"])


def ordered(df: pd.DataFrame, agents: Sequence[str] = (), then: Sequence[str] = ()) -> pd.DataFrame:
    """Rows in the thesis's order: environment, setting, `agents`' order, then `then`."""
    ranks = {
        "env": {v: i for i, v in enumerate(ENVS.values())},
        "setting": {v: i for i, v in enumerate(SETTINGS.values())},
        "agent": {a: i for i, a in enumerate(agents)},
    }
    keys = pd.DataFrame(index=df.index)
    for col, rank in ranks.items():
        if col in df and rank:
            keys[col] = df[col].map(rank)
    for col in then:
        keys[col] = df[col]
    if keys.columns.empty:
        return df.reset_index(drop=True)
    idx = keys.sort_values(list(keys.columns), kind="stable").index
    return df.loc[idx].reset_index(drop=True)


def mean_curves(curves: pd.DataFrame, value: str = "cumulative_reward") -> pd.DataFrame:
    """(env, setting, agent, step, mean, se, n): `value` over the tasks at each logged step."""
    if curves.empty:
        return pd.DataFrame(columns=["env", "setting", "agent", "step", "mean", "se", "n"])
    df = over_tasks(curves, ["env", "setting", "agent", "step"], value)
    return ordered(df, sorted(df["agent"].unique()), then=("step",))


# --- Fig. 3: regret against KL to the best proxy ---------------------------------------------


def loglog_fit(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least squares of log10 y on log10 x: (slope, intercept); NaNs for fewer than two
    distinct x (every x and y must be > 0)."""
    lx = np.log10(np.asarray(x, dtype=float))
    ly = np.log10(np.asarray(y, dtype=float))
    if lx.size < 2 or np.unique(lx).size < 2:
        return math.nan, math.nan
    slope, intercept = np.polyfit(lx, ly, 1)
    return float(slope), float(intercept)


#: Fig. 3's regret: in the planner's quadratic cost where the run has one (CartPole's reward
#: of one per step saturates once agent and oracle both balance: its regret is 0 in every
#: MLEMTRL run at tram's budgets), else in reward
FIG3_REGRET = ("cumulative_cost_regret", "cumulative_regret")


def regret_kl_frame(summaries: dict[str, dict], jobs: dict[str, Any]) -> pd.DataFrame:
    """(seed, setting, kl, regret, measure, shown) of each run: final cumulative regret
    (FIG3_REGRET: the cost regret where there is one) against KL(target || best proxy);
    `shown` where both are > 0 (the log-log plot's points)."""
    recs = []
    for key, summary in summaries.items():
        where = parse_scenario(jobs[key].scenario)
        kl = summary.get("kl_best_proxy")
        measure = next((m for m in FIG3_REGRET if summary.get(m) is not None), FIG3_REGRET[-1])
        regret = summary.get(measure)
        recs.append(
            {
                "seed": int(jobs[key].seed),
                "setting": SETTINGS[where[1]],
                "kl": math.nan if kl is None else float(kl),
                "regret": math.nan if regret is None else float(regret),
                "measure": measure,
            }
        )
    df = pd.DataFrame(recs, columns=["seed", "setting", "kl", "regret", "measure"])
    df["shown"] = (
        (df["regret"] > 0) & (df["kl"] > 0) & np.isfinite(df["kl"]) & np.isfinite(df["regret"])
    ).astype(bool)
    return ordered(df, then=("seed",))


# --- Table 1: transfer improvements ----------------------------------------------------------


def _with_origin(steps: Sequence[float], cum: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(steps, dtype=float)
    c = np.asarray(cum, dtype=float)
    order = np.argsort(s)
    s, c = s[order], c[order]
    if s.size == 0 or s[0] > 0:
        s, c = np.concatenate([[0.0], s]), np.concatenate([[0.0], c])
    return s, c


def transfer_quantities(steps: Sequence[float], cum: Sequence[float]) -> dict[str, float]:
    """One task's curve of cumulative reward C at logged steps s_1 < ... < s_m = T (the
    origin s_0 = 0, C_0 = 0 prepended):

    - jumpstart: mean reward per step over the first 10 % of the steps, C_j / s_j at the first
      logged s_j >= 0.1 T;
    - asymptotic: mean reward per step over the last 20 % of the steps (the slope of the
      cumulative curve there), (C_m - C_k) / (T - s_k) at the last logged s_k <= 0.8 T;
    - learning_steps: steps to 95 % of the asymptote, the first logged s_i whose interval rate
      r_i = (C_i - C_{i-1}) / (s_i - s_{i-1}) reaches r_1 + 0.95 (asymptotic - r_1), r_1 the
      first interval's rate; s_1 where asymptotic <= r_1 (nothing left to learn).
    """
    s, c = _with_origin(steps, cum)
    if s.size < 2:
        return {"jumpstart": math.nan, "asymptotic": math.nan, "learning_steps": math.nan}
    total = s[-1]
    j = int(np.argmax(s >= JUMPSTART_FRACTION * total - 1e-9 * total))
    j = max(j, 1)
    jumpstart = c[j] / s[j]
    k = int(np.nonzero(s[:-1] <= (1 - ASYMPTOTE_FRACTION) * total + 1e-9 * total)[0][-1])
    asymptotic = (c[-1] - c[k]) / (total - s[k])
    rates = np.diff(c) / np.diff(s)
    first = rates[0]
    if asymptotic <= first:
        learning = s[1]
    else:
        reached = np.nonzero(rates >= first + LEARNED_FRACTION * (asymptotic - first))[0]
        learning = s[1 + reached[0]] if reached.size else total
    return {
        "jumpstart": float(jumpstart),
        "asymptotic": float(asymptotic),
        "learning_steps": float(learning),
    }


TRANSFER_RULES = (
    "the rules, on one task's cumulative-reward curve C(s) at its logged steps s (origin "
    "C(0) = 0 prepended; T its last step):",
    "jumpstart: mean reward per step over the first 10 % of the steps, C(s)/s at the first "
    "logged s >= 0.1 T",
    "asymptotic: mean reward per step over the last 20 % of the steps, the slope "
    "(C(T) - C(s))/(T - s) from the last logged s <= 0.8 T",
    "learning_steps: steps to 95 % of the asymptote, the first logged step whose interval "
    "rate (C(s_i) - C(s_i-1))/(s_i - s_i-1) reaches r_1 + 0.95 (asymptotic - r_1), r_1 the "
    "first interval's rate (the first logged step where the rate never rises above r_1); a "
    "negative learning_steps_diff: the agent learns faster than PSRL",
)


def per_task_quantities(curves: pd.DataFrame) -> pd.DataFrame:
    """(env, setting, agent, seed, jumpstart, asymptotic, learning_steps, final_regret,
    final_reward): the rules on each run's curve."""
    cols = ["env", "setting", "agent", "seed", "jumpstart", "asymptotic", "learning_steps"]
    cols += ["final_regret", "final_reward"]
    recs = []
    for (env, setting, agent, seed), g in curves.groupby(
        ["env", "setting", "agent", "seed"], sort=False
    ):
        g = g.sort_values("step")
        q = transfer_quantities(g["step"].to_numpy(), g["cumulative_reward"].to_numpy())
        recs.append(
            {
                "env": env,
                "setting": setting,
                "agent": agent,
                "seed": int(seed),
                **q,
                "final_regret": float(g["cumulative_regret"].iloc[-1]),
                "final_reward": float(g["cumulative_reward"].iloc[-1]),
            }
        )
    return pd.DataFrame(recs, columns=cols)


QUANTITIES = ("jumpstart", "asymptotic", "learning_steps")
#: `x`: the mean over tasks, `x_se`: its standard error
TABLE_1_COLUMNS = (
    "env",
    "setting",
    "agent",
    "tasks",
    "regret",
    "regret_se",
    "pairs",
    *(c for q in QUANTITIES for c in (f"{q}_diff", f"{q}_diff_se")),
)


def transfer_table(
    per_task: pd.DataFrame, agents: Sequence[str] = LEARNERS, baseline: str = PSRL
) -> pd.DataFrame:
    """Per environment, setting and agent: the final regret and each rule's difference to
    `baseline`, paired by task (seed), mean and SE over tasks. The baseline's own row has its
    regret and no differences."""
    recs = []
    for (env, setting), g in per_task.groupby(["env", "setting"], sort=False):
        base = g[g["agent"] == baseline].set_index("seed")
        for agent in agents:
            mine = g[g["agent"] == agent].set_index("seed")
            if mine.empty:
                continue
            m, se, n = mean_se(mine["final_regret"])
            rec: dict[str, Any] = {
                "env": env,
                "setting": setting,
                "agent": agent,
                "tasks": n,
                "regret": m,
                "regret_se": se,
            }
            seeds = sorted(set(mine.index) & set(base.index)) if agent != baseline else []
            rec["pairs"] = len(seeds)
            for q in QUANTITIES:
                d = (mine.loc[seeds, q] - base.loc[seeds, q]).tolist() if seeds else []
                rec[f"{q}_diff"], rec[f"{q}_diff_se"], _n = mean_se(d)
            recs.append(rec)
    df = pd.DataFrame(recs, columns=list(TABLE_1_COLUMNS))
    df["tasks"] = df["tasks"].astype(int)
    df["pairs"] = df["pairs"].astype(int)
    return ordered(df, agents)


# --- Table 2: realisability and estimation ---------------------------------------------------

#: (column, how a run's summary gives it)
DIAGNOSTICS = (
    ("gap", lambda s: (s.get("target") or {}).get("realisability_gap")),
    ("gap_fitted", lambda s: s.get("realisability_gap_fitted")),
    ("estimation_error", lambda s: s.get("estimation_error_l1")),
    ("total_deviation", lambda s: s.get("total_deviation_l1")),
    ("kl_best_proxy", lambda s: s.get("kl_best_proxy")),
)


def _num(v) -> float:
    return math.nan if v is None else float(v)


def diagnostics_per_run(summaries: dict[str, dict], jobs: dict[str, Any]) -> pd.DataFrame:
    """(env, setting, agent, seed, <diagnostics>, in_hull, value_gap, e9_bound) per run."""
    recs = []
    for key, s in summaries.items():
        env, setting = parse_scenario(jobs[key].scenario)
        in_hull = (s.get("target") or {}).get("in_hull")
        recs.append(
            {
                "env": ENVS[env],
                "setting": SETTINGS[setting],
                "agent": jobs[key].agent,
                "seed": int(jobs[key].seed),
                **{name: _num(get(s)) for name, get in DIAGNOSTICS},
                "in_hull": math.nan if in_hull is None else float(bool(in_hull)),
                "value_gap": _num(s.get("value_gap")),
                "e9_bound": _num(s.get("e9_bound")),
            }
        )
    cols = ["env", "setting", "agent", "seed", *(n for n, _ in DIAGNOSTICS)]
    return pd.DataFrame(recs, columns=[*cols, "in_hull", "value_gap", "e9_bound"])


def diagnostics_table(per_run: pd.DataFrame, agents: Sequence[str] = TRANSFER) -> pd.DataFrame:
    """Per environment, setting and agent: each diagnostic's mean and SE over tasks, the share
    of targets inside the sources' hull and, where runs have the E.9 check (Chain), the mean
    value gap and bound and in how many runs value_gap <= e9_bound held."""
    recs = []
    for (env, setting, agent), g in per_run.groupby(["env", "setting", "agent"], sort=False):
        rec: dict[str, Any] = {"env": env, "setting": setting, "agent": agent, "tasks": len(g)}
        for name, _ in DIAGNOSTICS:
            rec[name], rec[f"{name}_se"], _n = mean_se(g[name])
        hull = g["in_hull"].dropna()
        rec["in_hull"] = float(hull.mean()) if len(hull) else math.nan
        e9 = g.dropna(subset=["value_gap", "e9_bound"])
        rec["value_gap"] = float(e9["value_gap"].mean()) if len(e9) else math.nan
        rec["e9_bound"] = float(e9["e9_bound"].mean()) if len(e9) else math.nan
        rec["e9_held"] = int((e9["value_gap"] <= e9["e9_bound"]).sum()) if len(e9) else pd.NA
        rec["e9_runs"] = len(e9) if len(e9) else pd.NA
        recs.append(rec)
    df = pd.DataFrame(recs)
    if df.empty:
        return df
    df = df[df["agent"].isin(agents)]
    for c in ("e9_held", "e9_runs"):
        df[c] = df[c].astype("Int64")
    return ordered(df, agents)
