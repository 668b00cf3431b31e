"""Table 3 from a hand-filled database: pooled rates, Wilson intervals, seed spread, paper row."""

import dataclasses

import pytest
from typer.testing import CliRunner

from tram.cli import app
from tram.report.paper_d.reports import TABLE_3
from tram.report.render import to_csv, to_latex, to_markdown
from tram.report.stats import wilson_interval
from tram.report.tables import build_outcome_table
from tram.store import open_store

PROV = {"code_version": "c0ffee", "code_dirty": False, "packages": {}, "host": "h"}

PLAN_TOML = """
[profiles.quick]
eval_episodes = 4
[scenarios.paperD-4cars]
env = "paperD"
params = { n_cars = 4 }
[agents.oracle]
kind = "always_take_way"
[experiments.paperD]
agents = ["oracle"]
scenarios = ["paperD-4cars"]
seeds = [0]
profile = "quick"
"""


def write_experiments(tmp_path, text):
    p = tmp_path / "experiments.toml"
    p.write_text(text)
    return p


def record_plan(db_url, exp, experiment, outcomes_by_agent, values=None, profile=None):
    """Plan `experiment` as a sweep would and record each eval job's episodes (the outcomes
    and per-episode values given per agent) instead of running it; returns the eval jobs."""
    from tram.config import load_experiments
    from tram.runner.plan import plan

    file = load_experiments(exp)
    jobs = [j for j in plan(file, experiment, profile) if j.kind == "eval"]
    s = open_store(db_url)
    s.add_sweep(
        experiment,
        profile or file.experiment(experiment).profile,
        "sha",
        "c0ffee",
        [j.row() for j in jobs],
    )
    for j in jobs:
        outs = outcomes_by_agent[j.agent]
        n = len(outs)
        eps = {
            "seed": j.seed,
            "index": list(range(n)),
            "outcome": outs,
            "return": [0.0] * n,
            "steps": [1] * n,
            "time": [10.0] * n,
            "success": [o in ("goal", "safe_stop") for o in outs],
        }
        if values and j.agent in values:
            eps["values"] = values[j.agent]
        s.record_result(j.key, {"wall_time_s": 1.0, "episodes": eps}, PROV)
    return jobs


def add_eval(
    store,
    key,
    agent,
    seed,
    outcomes,
    times,
    depends_on=None,
    profile="quick",
    env="paperD",
    success=("goal", "safe_stop"),
    values=None,
):
    row = {
        "key": key,
        "kind": "eval",
        "experiment": "e",
        "agent": agent,
        "agent_kind": "dqn",
        "scenario": "paperD-4cars",
        "seed": seed,
        "thresholds": {},
        "config": {"k": key, "env": {"kind": env}},
        "depends_on": depends_on,
    }
    store.add_sweep("e", profile, "sha", "c0ffee", [row])
    n = len(outcomes)
    store.record_result(
        key,
        {
            "wall_time_s": 1.0,
            "episodes": {
                "seed": seed,
                "index": list(range(n)),
                "outcome": outcomes,
                "return": [0.0] * n,
                "steps": [1] * n,
                "time": times,
                "success": [o in success for o in outcomes],
                **({"values": values} if values else {}),
            },
        },
        PROV,
    )


@pytest.fixture
def store(db_url):
    s = open_store(db_url)
    train = {
        "key": "t" * 64,
        "kind": "train",
        "experiment": "e",
        "agent": "oracle",
        "agent_kind": "dqn",
        "scenario": "paperD-4cars",
        "seed": 0,
        "thresholds": {},
        "config": {},
        "depends_on": None,
    }
    s.add_sweep("e", "quick", "sha", "c0ffee", [train])
    s.record_result("t" * 64, {"wall_time_s": 7200.0}, PROV)
    # seed 0: 8 goals (t=10), 2 collisions; seed 1: 6 goals (t=20), 2 safe stops (t=30), 2 deadlocks
    add_eval(s, "a" * 64, "oracle", 0, ["goal"] * 8 + ["collision"] * 2, [10.0] * 10, "t" * 64)
    add_eval(
        s,
        "b" * 64,
        "oracle",
        1,
        ["goal"] * 6 + ["safe_stop"] * 2 + ["deadlock"] * 2,
        [20.0] * 6 + [30.0] * 2 + [5.0] * 2,
        "t" * 64,
    )
    return s


def test_pooled_rates_intervals_and_spread(store):
    table = build_outcome_table(store, TABLE_3, paper_labels={"oracle": "Oracle DQN"})
    (row,) = table.rows
    assert row.episodes == 20 and row.seeds == 2
    goal = row.rates["goal"]
    assert goal.value == pytest.approx(70.0)
    lo, hi = wilson_interval(14, 20)
    assert (goal.lo, goal.hi) == pytest.approx((100 * lo, 100 * hi))
    assert goal.seed_sd == pytest.approx(100 * 0.141421356, rel=1e-6)  # sd of 0.8, 0.6
    assert row.rates["collision"].value == pytest.approx(10.0)
    assert row.rates["timeout"].value == 0.0
    # Success = goal or safe stop: (8*10 + 6*20 + 2*30) / 16.
    assert row.success_time == pytest.approx(260 / 16)
    assert row.training_time_h == pytest.approx(2.0)
    assert row.paper["goal"] == 84.50 and row.paper_label == "Oracle DQN"


def test_renderers_label_the_paper_row(store):
    table = build_outcome_table(store, TABLE_3, paper_labels={"oracle": "Oracle DQN"})
    md = to_markdown(table)
    assert "paper: Oracle DQN" in md and "84.50" in md and "70.00 [" in md
    tex = to_latex(table)
    assert r"\begin{tabular}" in tex and r"\textit{paper: Oracle DQN}" in tex
    csv = to_csv(table).splitlines()
    assert csv[0].startswith("source,agent")
    assert csv[1].startswith("ours,oracle") and csv[2].startswith("paper,Oracle DQN")


def test_profile_filter(store):
    assert build_outcome_table(store, TABLE_3, profile="paper").rows == []
    assert len(build_outcome_table(store, TABLE_3, profile="quick").rows) == 1


def test_cli_report(db_url, tmp_path):
    # A report is built from an experiment's plan: the runs are recorded under planned keys.
    exp = write_experiments(tmp_path, PLAN_TOML)
    record_plan(db_url, exp, "paperD", {"oracle": ["goal"] * 3 + ["collision"]})
    r = CliRunner().invoke(
        app, ["report", "--table", "3", "--db", db_url, "--format", "csv", "-e", str(exp)]
    )
    assert r.exit_code == 0, r.output
    assert "ours,oracle" in r.output
    r = CliRunner().invoke(app, ["report", "--table", "9", "--db", db_url])
    assert r.exit_code == 2 and "unknown table" in r.output
    r = CliRunner().invoke(app, ["report", "--list"])
    assert r.exit_code == 0 and "Table 3" in r.output


def test_paper_row_only_at_paper_threshold_and_no_training_time_for_reused_weights(db_url):
    s = open_store(db_url)
    for key, zeta in (("c" * 64, 0.5), ("d" * 64, 0.9)):
        row = {
            "key": key,
            "kind": "eval",
            "experiment": "e",
            "agent": "qmdp-ie",
            "agent_kind": "qmdp_ie",
            "scenario": "paperD-4cars",
            "seed": 0,
            "thresholds": {"zeta_threshold": zeta},
            "config": {"k": key, "env": {"kind": "paperD"}},
            "depends_on": None,
        }
        s.add_sweep("e", "quick", "sha", "c0ffee", [row])
        s.record_result(
            key,
            {
                "episodes": {
                    "seed": 0,
                    "index": [0, 1],
                    "outcome": ["goal"] * 2,
                    "return": [0, 0],
                    "steps": [1, 1],
                    "time": [9, 9],
                    "success": [True, True],
                }
            },
            PROV,
        )
    rows = build_outcome_table(s, TABLE_3, paper_labels={"qmdp-ie": "QMDP-IE"}).rows
    by_zeta = {r.thresholds["zeta_threshold"]: r for r in rows}
    assert by_zeta[0.5].paper is None
    assert by_zeta[0.9].paper["goal"] == 80.00
    assert all(r.training_time_h is None for r in rows)


def test_an_unknown_outcome_counts_in_the_totals_and_is_named(db_url):
    s = open_store(db_url)
    add_eval(s, "e" * 64, "oracle", 0, ["goal"] * 3 + ["teleported"], [10.0] * 4)
    table = build_outcome_table(s, TABLE_3)
    (row,) = table.rows
    assert row.episodes == 4  # never silently dropped
    assert row.rates["goal"].value == pytest.approx(75.0)
    assert table.unknown == {"teleported": 1}
    assert table.notes == ["unknown outcome 'teleported': 1 episodes (in the totals, in no column)"]


@pytest.fixture
def paper_x(monkeypatch):
    """Another paper's env kind with outcomes of its own (as Papers A-C, E will have)."""
    from tram.contract import envs

    spec = envs.OutcomeSpec(
        codes={1: "win", 2: "loss", 3: "late"},
        success=("win",),
        terminal=("win", "loss"),
        order=("loss", "win", "late"),
    )
    kind = dataclasses.replace(envs.env_kinds()["paperD"], name="paperX", outcomes=spec)
    monkeypatch.setitem(envs.ENV_KINDS, "paperX", kind)
    return kind


def test_columns_are_the_env_kinds_outcome_labels(db_url, paper_x):
    s = open_store(db_url)
    add_eval(
        s,
        "f" * 64,
        "x-agent",
        0,
        ["win", "win", "loss", "goal"],
        [4.0, 6.0, 9.0, 1.0],
        env="paperX",
        success=("win",),
    )
    table = build_outcome_table(s, TABLE_3)
    assert table.outcomes == ("loss", "win", "late")  # the spec's order
    (row,) = table.rows
    assert list(row.rates) == ["loss", "win", "late"]
    assert row.rates["win"].value == pytest.approx(50.0)
    assert row.rates["late"].value == 0.0
    assert row.success_time == pytest.approx(5.0)  # wins only
    assert table.unknown == {"goal": 1}  # Paper D's label means nothing to this kind


def test_runs_of_two_env_kinds_in_one_table_are_refused(db_url, paper_x):
    from tram.errors import TramError

    s = open_store(db_url)
    add_eval(s, "f" * 64, "x-agent", 0, ["win"], [4.0], env="paperX", success=("win",))
    add_eval(s, "g" * 64, "d-agent", 0, ["goal"], [4.0])
    with pytest.raises(TramError, match="env kinds"):
        build_outcome_table(s, TABLE_3)


def test_extra_episode_values_mean_and_share_with_wilson_intervals(db_url):
    s = open_store(db_url)
    add_eval(
        s,
        "h" * 64,
        "ens",
        0,
        ["goal"] * 4,
        [10.0] * 4,
        values={"fallback_used": [1.0, 0.0, 0.0, 1.0], "c_v": [0.1, 0.2, 0.3, 0.4]},
    )
    add_eval(
        s,
        "i" * 64,
        "ens",
        1,
        ["goal"] * 4,
        [10.0] * 4,
        values={"fallback_used": [1.0, 1.0, 1.0, 0.0], "c_v": [0.5, float("nan"), 0.7, 0.9]},
    )
    (row,) = build_outcome_table(s, TABLE_3).rows
    fb, cv = row.values["fallback_used"], row.values["c_v"]
    assert fb.n == 8 and fb.mean == pytest.approx(0.625)
    lo, hi = wilson_interval(5, 8)
    assert (fb.share.value, fb.share.lo, fb.share.hi) == pytest.approx((62.5, 100 * lo, 100 * hi))
    assert fb.share.seed_sd == pytest.approx(100 * 0.1767767, rel=1e-6)  # sd of 0.5, 0.75
    # NaN (stored as null) is no value: 7 of 8 episodes report c_v
    assert cv.n == 7 and cv.mean == pytest.approx(3.1 / 7) and cv.share is None
