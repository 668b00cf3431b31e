"""Paper C's table and figures, registered as C1 (table) and C4-C8 (figures).

    C1  in-distribution results of Ensemble RPF at every c_v_safe (inf = without the criterion)
        and of the DQN baseline (§4.1's text: "the confidence criterion ... removed all
        collisions"; the thesis has no such table, Tables 1-2 are parameters)
    C4  goal proportion and return over training steps, mean ± sd over seeds, RPF vs DQN
    C5  c_v of the chosen action over training: mean, percentiles 10-90 and 1-99
    C6  c_v over the decisions before an in-distribution collision (replayed from the checkpoint)
    C7  collisions and a_safe use against the surrounding vehicles' set speed (`tram eval
        --ood-speed` runs), with and without the criterion, and DQN
    C8  one episode at 20 m/s with and without the criterion (replayed), drawn as scenes
    Ctradeoff  collisions against timeouts over the c_v_safe axis, in distribution and at every
        evaluated set speed (beyond the paper)

Fig. 7's numbers also carry, for Ensemble RPF without the criterion, the AUROC of the chosen
action's c_v as a detector of each set speed against in distribution
(`tram.report.auroc`), and every auto threshold its resolved values per seed.

All are built from the runs of the `paperC` experiment's plan (or `--experiment`'s).
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from tram.errors import TramError
from tram.report.builders import figure_path, plan_table, scenario_of
from tram.report.curves import metrics_frame, over_seeds, train_jobs
from tram.report.labels import agent_label
from tram.report.registry import (
    FigureReport,
    ReportContext,
    ReportSpec,
    register_report,
)
from tram.report.stats import mean_and_spread
from tram.report.tables import POINTS, TableSpec, build_outcome_table, rate_columns

SCENARIO = "paperC"
RPF, DQN = "rpf", "dqn-c"
CV_SAFE = 0.2  # the criterion the figures compare against (Paper C §4.1)
OOD_SPEED = 20.0  # Fig. 8's set speed

TABLE_1 = TableSpec(
    "1",
    "Paper C: in-distribution results with and without the confidence "
    "criterion (c_v_safe = inf: without)",
    SCENARIO,
    {},
    training_time=True,
)


def _scenario(ctx: ReportContext) -> str:
    return scenario_of(ctx, SCENARIO)


def _output(ctx: ReportContext, number: str) -> Path:
    return figure_path(ctx, f"paperC-fig{number}")


def _no_runs(ctx: ReportContext, what: str, number: str, fix: str | None = None) -> TramError:
    return TramError(
        f"no {what} in the plan of experiment {ctx.experiment!r} (profile "
        f"{ctx.profile}) for figure {number}",
        fix or f"run `tram sweep {ctx.experiment}` first, or pass --experiment",
    )


# --- learning curves (Figs. 4-5) ---------------------------------------------------------

LEARNING = ("goal_rate", "mean_return", "collision_rate")
CV_STATS = ("cv_mean", "cv_p01", "cv_p10", "cv_p50", "cv_p90", "cv_p99")


def _fig4(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_c.figures import figure_learning

    agents = [ctx.agent] if ctx.agent else None
    jobs = train_jobs(ctx, _scenario(ctx), agents)
    raw = metrics_frame(ctx.store, jobs, LEARNING)
    if raw.empty:
        raise _no_runs(ctx, "finished training runs with learning curves", "4")
    df = over_seeds(raw, LEARNING)
    path = figure_learning(df, _output(ctx, "4"), FIG_4.title)
    return FigureReport(
        path,
        df,
        "step",
        shown=(
            "agent",
            "seeds",
            "goal_rate_mean",
            "goal_rate_sd",
            "mean_return_mean",
            "mean_return_sd",
        ),
    )


def _fig5(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_c.figures import figure_cv

    jobs = train_jobs(ctx, _scenario(ctx), [ctx.agent or RPF])
    raw = metrics_frame(ctx.store, jobs, CV_STATS)
    if raw.empty:
        raise _no_runs(ctx, f"finished training runs of {ctx.agent or RPF!r} with c_v metrics", "5")
    df = over_seeds(raw, CV_STATS)
    path = figure_cv(df, _output(ctx, "5"), FIG_5.title)
    return FigureReport(
        path,
        df,
        "step",
        shown=("seeds", "cv_mean_mean", "cv_p01_mean", "cv_p10_mean", "cv_p90_mean", "cv_p99_mean"),
    )


# --- replayed episodes (Figs. 6 and 8) ------------------------------------------------------


def _rpf_agent(ctx: ReportContext, weights: str, c_v_safe: float, thresholds: dict):
    from tram.agents.ensemble.agent import RPFAgent
    from tram.agents.ensemble.criterion import DEFAULT_CV_MEAN_FLOOR

    ckpt = ctx.store.checkpoint_file(weights)
    if ckpt is None or not Path(ckpt).exists():
        raise TramError(
            f"checkpoint of training run {weights[:12]} is missing",
            "rerun the sweep after restoring the checkpoints folder",
        )
    return RPFAgent.load(
        ckpt,
        c_v_safe=c_v_safe,
        trace=True,
        cv_mean_floor=thresholds.get("cv_mean_floor", DEFAULT_CV_MEAN_FLOOR),
    )


def _without_criterion(runs) -> list:
    return [r for r in runs if math.isinf(r.thresholds.get("c_v_safe", CV_SAFE))]


def _collision(ctx: ReportContext, runs, number: str):
    """The --episode-th collision (0 = the first) of the runs, as (run, episode index)."""
    from tram.report.paper_c import data as D

    by_key = {r.key: r for r in runs}
    hits = D.episodes_with(ctx.store, sorted(by_key), "collision")
    if hits.empty:
        return None
    if ctx.episode >= len(hits):
        raise TramError(
            f"figure {number}: --episode {ctx.episode}, but there are {len(hits)} collisions",
            f"pick 0..{len(hits) - 1}",
        )
    hit = hits.sort_values(["key", "index"]).iloc[ctx.episode]
    return by_key[hit["key"]], int(hit["index"])


def _fig6(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_c import data as D
    from tram.report.paper_c.figures import ACTION_NAMES, figure_trace

    scenario, agent = _scenario(ctx), ctx.agent or RPF
    plan_evals = {
        j.key for j in ctx.jobs if j.kind == "eval" and j.agent == agent and j.scenario == scenario
    }
    trains = set(train_jobs(ctx, scenario, [agent]))
    runs = [r for r in D.eval_runs(ctx.store, scenario, trains) if r.key in plan_evals]
    runs = _without_criterion(runs)
    if not runs:
        raise _no_runs(
            ctx,
            f"evaluations of {agent!r} without the criterion (c_v_safe = inf)",
            "6",
            f"add inf to the c_v_safe thresholds and run `tram sweep {ctx.experiment}`",
        )
    found = _collision(ctx, runs, "6")
    if found is None:
        raise TramError(
            f"figure 6: {agent!r} without the criterion has no in-distribution "
            f"collision in {sum(r.config.get('episodes', 0) for r in runs)} "
            "evaluation episodes",
            "nothing to draw (evaluate more episodes with a larger profile)",
        )
    run, index = found
    env_kind = ctx.env_kind(scenario)
    params, seed = run.config["env"]["params"], run.config["episode_seed"]
    base = D.replay_episode(
        _rpf_agent(ctx, run.weights, math.inf, run.thresholds), env_kind, params, seed, index
    )
    crit = D.replay_episode(
        _rpf_agent(ctx, run.weights, CV_SAFE, run.thresholds), env_kind, params, seed, index
    )
    df = D.trace_frame(base, ACTION_NAMES)
    df.insert(0, "episode", index)
    title = (
        f"{FIG_6.title}\n{agent} seed {run.seed}, episode {index}: {base.outcome} without "
        f"the criterion,\n{crit.outcome} with c_v_safe = {CV_SAFE:g} (t = 0: the episode's "
        "end)"
    )
    path = figure_trace(df, _output(ctx, "6"), title, CV_SAFE)
    return FigureReport(
        path, df, "t_to_end", shown=("action", "fallback", "cv_chosen", "ego_p", "ego_v")
    )


def _fig8(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_c import data as D
    from tram.report.paper_c.figures import ACTION_NAMES, figure_ood_episode

    scenario, agent = _scenario(ctx), ctx.agent or RPF
    env_kind = ctx.env_kind(scenario)
    trains = train_jobs(ctx, scenario, [agent])
    done = ctx.store.statuses(list(trains))
    trains = {k: j for k, j in trains.items() if done.get(k) == "done"}
    if not trains:
        raise _no_runs(ctx, f"finished trainings of {agent!r}", "8")
    runs = [
        r
        for r in D.eval_runs(ctx.store, scenario, set(trains))
        if r.overrides.get("ood_speed") == OOD_SPEED
    ]
    found = _collision(ctx, _without_criterion(runs), "8") if runs else None
    if found is not None:  # a collision without the criterion, as the thesis's example
        run, index = found
        weights, thresholds, seed = run.weights, run.thresholds, run.config["episode_seed"]
    else:  # no OOD evaluation yet: episode --episode of the first seed's test episodes
        from tram.runner.plan import eval_seed

        job = min(trains.values(), key=lambda j: j.seed)
        weights, thresholds, seed, index = job.key, {}, eval_seed(job.seed), ctx.episode
    train_env = trains[weights].config["env"]["params"]
    params = env_kind.apply_overrides(train_env, {"ood_speed": OOD_SPEED})
    reps = {
        "without criterion": D.replay_episode(
            _rpf_agent(ctx, weights, math.inf, thresholds), env_kind, params, seed, index
        ),
        f"c_v_safe = {CV_SAFE:g}": D.replay_episode(
            _rpf_agent(ctx, weights, CV_SAFE, thresholds), env_kind, params, seed, index
        ),
    }
    frames = []
    for name, rep in reps.items():
        f = D.trace_frame(rep, ACTION_NAMES)
        f.insert(0, "policy", name)
        f.insert(1, "outcome", rep.outcome)
        frames.append(f)
    df = pd.concat(frames, ignore_index=True)
    title = (
        f"{FIG_8.title}\n{agent} seed {trains[weights].seed}, episode {index} at {OOD_SPEED:g} m/s"
    )
    path = figure_ood_episode(reps, _output(ctx, "8"), title, CV_SAFE)
    return FigureReport(
        path, df, "t", shown=("policy", "outcome", "action", "fallback", "cv_chosen")
    )


# --- out of distribution (Fig. 7) -------------------------------------------------------------


def ood_frame(ctx: ReportContext, scenario: str, agents: list[str] | None = None) -> pd.DataFrame:
    """Per set speed, agent and thresholds: outcome shares and a_safe use with Wilson
    intervals, from the OOD evaluations of the plan's trained checkpoints."""
    from tram.report.paper_c import data as D

    trains = set(train_jobs(ctx, scenario, agents))
    runs = D.one_per_cell(
        [r for r in D.eval_runs(ctx.store, scenario, trains) if "ood_speed" in r.overrides]
    )
    return _outcome_frame(ctx, scenario, runs, lambda r: r.overrides["ood_speed"])


def _outcome_frame(ctx: ReportContext, scenario: str, runs, speed_of) -> pd.DataFrame:
    """Rows per speed (speed_of(run); NaN: in distribution), agent and thresholds."""
    from tram.agents.ensemble.calibration import AUTO_AXIS
    from tram.report import auroc as A

    configs = {r.key: r.config for r in runs}
    recs = []
    # in distribution (NaN) first; NaN != NaN, so runs are matched by a key of their own
    cell = {r.key: ("in", 0.0) if math.isnan(speed_of(r)) else ("ood", speed_of(r)) for r in runs}
    for where, speed in sorted(set(cell.values())):
        keys = [k for k, c in cell.items() if c == (where, speed)]
        speed = math.nan if where == "in" else speed
        table = build_outcome_table(
            ctx.store,
            POINTS,
            scenario=scenario,
            profile=ctx.profile,
            run_keys=keys,
            outcomes=ctx.env_kind(scenario).outcomes,
        )
        for row in table.rows:
            got = row.resolved.get("c_v_safe", [])  # in seed order
            aurocs = (
                A.run_aurocs(ctx.store, {k: configs[k] for k in row.run_keys})
                if not math.isnan(speed)
                else {}
            )
            auroc_mean, auroc_sd = mean_and_spread([a for a, _, _ in aurocs.values()])
            rec = {
                "ood_speed": speed,
                "agent": row.agent,
                "label": agent_label(row.agent, row.thresholds),
                "c_v_safe": row.thresholds.get("c_v_safe", math.nan),
                "c_v_safe_auto": row.thresholds.get(AUTO_AXIS, math.nan),
                "c_v_safe_resolved": " ".join(f"{v:.4g}" for v in got),
                "c_v_safe_resolved_mean": sum(got) / len(got) if got else math.nan,
                "cv_auroc": auroc_mean,
                "cv_auroc_seed_sd": auroc_sd,
                "cv_auroc_seeds": len(aurocs),
                "episodes": row.episodes,
                "seeds": row.seeds,
            }
            rec.update(rate_columns(row.rates, seed_sd=True))
            fb = row.values.get("fallback_used")
            share = fb.share if fb is not None else None
            rec.update(
                {
                    "fallback_pct": share.value if share else math.nan,
                    "fallback_lo": share.lo if share else math.nan,
                    "fallback_hi": share.hi if share else math.nan,
                }
            )
            recs.append(rec)
    df = pd.DataFrame.from_records(recs)
    if df.empty:
        return df
    # without the criterion first, then by decreasing threshold, agents without one last
    df["_last"] = df["c_v_safe"].isna() & df["c_v_safe_auto"].isna()
    df["_cv"] = -df["c_v_safe"].fillna(0.0)  # auto rows after the numbers
    return (
        df.sort_values(["_last", "_cv", "agent", "ood_speed"])
        .drop(columns=["_last", "_cv"])
        .reset_index(drop=True)
    )


def _fig7(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_c.figures import figure_ood

    scenario = _scenario(ctx)
    df = ood_frame(ctx, scenario, [ctx.agent] if ctx.agent else None)
    if df.empty:
        raise _no_runs(
            ctx,
            "out-of-distribution evaluations",
            "7",
            f"run `tram eval --ood-speed 10:20:2 --experiment {ctx.experiment}` first",
        )
    path = figure_ood(df, _output(ctx, "7"), FIG_7.title)
    return FigureReport(
        path,
        df,
        "ood_speed",
        shown=(
            "label",
            "episodes",
            "collision_pct",
            "goal_pct",
            "timeout_pct",
            "fallback_pct",
            "cv_auroc",
        ),
    )


# --- the collision / timeout trade-off over c_v_safe (beyond the paper) ----------------------


def tradeoff_frame(ctx: ReportContext, scenario: str, agent: str = RPF) -> pd.DataFrame:
    """Ensemble RPF at every c_v_safe of the plan (and of `tram eval --cv-safe`), in
    distribution (ood_speed NaN: the plan's evaluations) and at every evaluated set speed."""
    from tram.report.paper_c import data as D

    trains = set(train_jobs(ctx, scenario, [agent]))
    plan_evals = ctx.eval_keys(scenario, agent)
    runs = D.one_per_cell(
        [
            r
            for r in D.eval_runs(ctx.store, scenario, trains)
            if r.key in plan_evals or "ood_speed" in r.overrides
        ]
    )
    if not runs:
        return pd.DataFrame()
    return _outcome_frame(ctx, scenario, runs, lambda r: r.overrides.get("ood_speed", math.nan))


def _tradeoff(ctx: ReportContext) -> FigureReport:
    from tram.report.paper_c.figures import figure_tradeoff

    scenario = _scenario(ctx)
    df = tradeoff_frame(ctx, scenario, ctx.agent or RPF)
    if df.empty:
        raise _no_runs(ctx, f"evaluations of {ctx.agent or RPF!r}", "tradeoff")
    df.insert(0, "condition", df["ood_speed"].map(_condition))
    path = figure_tradeoff(df, _output(ctx, "-tradeoff"), FIG_TRADEOFF.title)
    return FigureReport(
        path,
        df,
        "condition",
        shown=("label", "episodes", "collision_pct", "timeout_pct", "fallback_pct"),
    )


def _condition(speed: float) -> str:
    return "in distribution" if math.isnan(speed) else f"{speed:g} m/s"


C1 = register_report(
    ReportSpec("C", "1", "table", TABLE_1.title, "paperC", plan_table(TABLE_1), scenario=SCENARIO)
)
FIG_4 = register_report(
    ReportSpec(
        "C",
        "4",
        "figure",
        "Paper C Fig. 4: goal proportion and return over training, RPF vs DQN",
        "paperC",
        _fig4,
        scenario=SCENARIO,
        options={"--agent": "all"},
    )
)
FIG_5 = register_report(
    ReportSpec(
        "C",
        "5",
        "figure",
        "Paper C Fig. 5: c_v of the chosen action over training",
        "paperC",
        _fig5,
        scenario=SCENARIO,
        options={"--agent": RPF},
    )
)
FIG_6 = register_report(
    ReportSpec(
        "C",
        "6",
        "figure",
        "Paper C Fig. 6: c_v before an in-distribution collision",
        "paperC",
        _fig6,
        scenario=SCENARIO,
        options={"--agent": RPF, "--episode": "0 (which collision)"},
    )
)
FIG_7 = register_report(
    ReportSpec(
        "C",
        "7",
        "figure",
        "Paper C Fig. 7: collisions and a_safe use against the set speed",
        "paperC",
        _fig7,
        scenario=SCENARIO,
        options={"--agent": "all"},
    )
)
FIG_8 = register_report(
    ReportSpec(
        "C",
        "8",
        "figure",
        "Paper C Fig. 8: one episode at 20 m/s with and without the criterion",
        "paperC",
        _fig8,
        scenario=SCENARIO,
        options={"--agent": RPF, "--episode": "0"},
    )
)
FIG_TRADEOFF = register_report(
    ReportSpec(
        "C",
        "tradeoff",
        "figure",
        "Beyond Paper C: collisions against timeouts over c_v_safe, in and out of distribution",
        "paperC",
        _tradeoff,
        scenario=SCENARIO,
        options={"--agent": RPF},
    )
)
