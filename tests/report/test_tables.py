"""Table 3 from a hand-filled database: pooled rates, Wilson intervals, seed spread, paper row."""

import pytest
from typer.testing import CliRunner

from tram.cli import app
from tram.report.render import to_csv, to_latex, to_markdown
from tram.report.stats import wilson_interval
from tram.report.tables import TABLES, build_outcome_table
from tram.store import open_store

PROV = {"code_version": "c0ffee", "code_dirty": False, "packages": {}, "host": "h"}


def add_eval(store, key, agent, seed, outcomes, times, depends_on=None, profile="quick"):
    row = {"key": key, "kind": "eval", "experiment": "e", "agent": agent,
           "agent_kind": "dqn", "scenario": "paperD-4cars", "seed": seed,
           "thresholds": {}, "config": {"k": key}, "depends_on": depends_on}
    store.add_sweep("e", profile, "sha", "c0ffee", [row])
    n = len(outcomes)
    store.record_result(key, {"wall_time_s": 1.0, "episodes": {
        "seed": seed, "index": list(range(n)), "outcome": outcomes, "return": [0.0] * n,
        "steps": [1] * n, "time": times,
        "success": [o in ("goal", "safe_stop") for o in outcomes]}}, PROV)


@pytest.fixture
def store(db_url):
    s = open_store(db_url)
    train = {"key": "t" * 64, "kind": "train", "experiment": "e", "agent": "oracle",
             "agent_kind": "dqn", "scenario": "paperD-4cars", "seed": 0, "thresholds": {},
             "config": {}, "depends_on": None}
    s.add_sweep("e", "quick", "sha", "c0ffee", [train])
    s.record_result("t" * 64, {"wall_time_s": 7200.0}, PROV)
    # seed 0: 8 goals (t=10), 2 collisions; seed 1: 6 goals (t=20), 2 safe stops (t=30), 2 deadlocks
    add_eval(s, "a" * 64, "oracle", 0, ["goal"] * 8 + ["collision"] * 2, [10.0] * 10, "t" * 64)
    add_eval(s, "b" * 64, "oracle", 1, ["goal"] * 6 + ["safe_stop"] * 2 + ["deadlock"] * 2,
             [20.0] * 6 + [30.0] * 2 + [5.0] * 2, "t" * 64)
    return s


def test_pooled_rates_intervals_and_spread(store):
    table = build_outcome_table(store, TABLES["3"], paper_labels={"oracle": "Oracle DQN"})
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
    table = build_outcome_table(store, TABLES["3"], paper_labels={"oracle": "Oracle DQN"})
    md = to_markdown(table)
    assert "paper: Oracle DQN" in md and "84.50" in md and "70.00 [" in md
    tex = to_latex(table)
    assert r"\begin{tabular}" in tex and r"\textit{paper: Oracle DQN}" in tex
    csv = to_csv(table).splitlines()
    assert csv[0].startswith("source,agent")
    assert csv[1].startswith("ours,oracle") and csv[2].startswith("paper,Oracle DQN")


def test_profile_filter(store):
    assert build_outcome_table(store, TABLES["3"], profile="paper").rows == []
    assert len(build_outcome_table(store, TABLES["3"], profile="quick").rows) == 1


def test_cli_report(store, db_url, tmp_path):
    r = CliRunner().invoke(app, ["report", "--table", "3", "--db", db_url, "--format", "csv",
                                 "-e", str(tmp_path / "none.toml")])
    assert r.exit_code == 0, r.output
    assert "ours,oracle" in r.output
    r = CliRunner().invoke(app, ["report", "--table", "9", "--db", db_url])
    assert r.exit_code == 2 and "unknown table" in r.output
    r = CliRunner().invoke(app, ["report", "--list"])
    assert r.exit_code == 0 and "Table 3" in r.output


def test_paper_row_only_at_paper_threshold_and_no_training_time_for_reused_weights(db_url):
    s = open_store(db_url)
    for key, zeta in (("c" * 64, 0.5), ("d" * 64, 0.9)):
        row = {"key": key, "kind": "eval", "experiment": "e", "agent": "qmdp-ie",
               "agent_kind": "qmdp_ie", "scenario": "paperD-4cars", "seed": 0,
               "thresholds": {"zeta_threshold": zeta}, "config": {"k": key}, "depends_on": None}
        s.add_sweep("e", "quick", "sha", "c0ffee", [row])
        s.record_result(key, {"episodes": {"seed": 0, "index": [0, 1], "outcome": ["goal"] * 2,
                                           "return": [0, 0], "steps": [1, 1], "time": [9, 9],
                                           "success": [True, True]}},
                        PROV)
    rows = build_outcome_table(s, TABLES["3"], paper_labels={"qmdp-ie": "QMDP-IE"}).rows
    by_zeta = {r.thresholds["zeta_threshold"]: r for r in rows}
    assert by_zeta[0.5].paper is None
    assert by_zeta[0.9].paper["goal"] == 80.00
    assert all(r.training_time_h is None for r in rows)
