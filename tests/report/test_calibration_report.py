"""The Paper D calibration report (issue 9): candidates beside the thesis, one distance each."""

import csv

import pytest
from test_tables import PROV, write_experiments
from typer.testing import CliRunner

from tram.cli import app
from tram.report.paper_d.calibration import TARGETS, total_variation
from tram.store import open_store

CAL_TOML = """
[profiles.cal]
eval_episodes = 20
[scenarios.cal-a-1car]
env = "paperD"
params = { n_cars = 1, yield_release = "ego_cleared" }
[scenarios.cal-a-4cars]
env = "paperD"
params = { n_cars = 4, yield_release = "ego_cleared" }
[scenarios.cal-b-1car]
env = "paperD"
params = { n_cars = 1, yield_release = "stand_time" }
[scenarios.cal-b-4cars]
env = "paperD"
params = { n_cars = 4, yield_release = "stand_time" }
[agents.oracle-dqn]
kind = "always_take_way"
[agents.dqn-true]
kind = "always_yield"
[agents.dqn]
kind = "always_yield"
[agents.time-gap]
kind = "time_gap"
[experiments.calibrate-paperD]
agents = ["oracle-dqn", "dqn-true", "dqn", "time-gap"]
scenarios = ["cal-a-1car", "cal-a-4cars", "cal-b-1car", "cal-b-4cars"]
seeds = [0]
profile = "cal"
"""

G, S, C = "goal", "safe_stop", "collision"
OUTCOMES = {  # (agent, scenario) -> recorded episodes
    ("oracle-dqn", "cal-a-4cars"): [G] * 17 + [S] * 3,  # 85 / 15 / 0 / 0
    ("dqn-true", "cal-a-1car"): [G] * 20,
    ("dqn-true", "cal-a-4cars"): [G] * 7 + [S] * 10 + [C] * 3,  # 35 / 50 / 15: the thesis
    ("oracle-dqn", "cal-b-4cars"): [C] * 20,
    ("dqn-true", "cal-b-1car"): [G] * 20,
    ("dqn-true", "cal-b-4cars"): [G] * 20,
    ("dqn", "cal-a-1car"): [G] * 20,  # the noisy-observation DQN: all goal at 4 cars too
    ("dqn", "cal-a-4cars"): [G] * 20,
}


def _record(db_url, exp):
    from tram.config import load_experiments
    from tram.runner.plan import plan

    jobs = [j for j in plan(load_experiments(exp), "calibrate-paperD") if j.kind == "eval"]
    s = open_store(db_url)
    s.add_sweep("calibrate-paperD", "cal", "sha", "c0ffee", [j.row() for j in jobs])
    for j in jobs:
        outs = OUTCOMES.get((j.agent, j.scenario), [C, G])  # others: not compared
        n = len(outs)
        s.record_result(
            j.key,
            {
                "wall_time_s": 1.0,
                "episodes": {
                    "seed": j.seed,
                    "index": list(range(n)),
                    "outcome": outs,
                    "return": [0.0] * n,
                    "steps": [1] * n,
                    "time": [12.0] * n,
                    "success": [o in (G, S) for o in outs],
                },
            },
            PROV,
        )
    s.close()


def test_total_variation_by_hand():
    assert total_variation({"goal": 85.0, "safe_stop": 15.0}, TARGETS[0].shares) == pytest.approx(
        0.5 * (0.5 + 0.55 + 1.05)
    )
    assert total_variation({"goal": 100.0}, {"goal": 100.0}) == 0.0
    assert total_variation({"collision": 100.0}, {"goal": 100.0}) == 100.0


def test_calibration_report_ranks_candidates_by_distance(db_url, tmp_path):
    exp = write_experiments(tmp_path, CAL_TOML)
    _record(db_url, exp)
    out = tmp_path / "cal.png"
    r = CliRunner().invoke(
        app,
        ["report", "--figure", "Dcal", "--db", db_url, "-e", str(exp), "-o", str(out), "-f", "csv"],
    )
    assert r.exit_code == 0, r.output
    rows = {row["candidate"]: row for row in csv.DictReader(out.with_suffix(".csv").open())}
    assert "candidate,episodes,seeds,distance_pp" in r.output  # the same numbers on stdout
    # nearest first, the thesis last; a candidate per variant of the DQN without intention
    assert list(rows) == ["a/true", "a/noisy", "b/true", "b/noisy", "thesis"]
    # a/true: Oracle 1.05 pp off, the DQN rows on the thesis: mean (1.05 + 0 + 0) / 3
    assert float(rows["a/true"]["distance_pp"]) == pytest.approx(1.05 / 3)
    # a/noisy: the same Oracle, the noisy DQN all goal at 4 cars (65 pp off)
    assert float(rows["a/noisy"]["distance_pp"]) == pytest.approx((1.05 + 0.0 + 65.0) / 3)
    # b: Oracle all collisions (98.95), DQN at 1 car on target (0), at 4 cars all goal (65)
    assert float(rows["b/true"]["distance_pp"]) == pytest.approx((98.95 + 0.0 + 65.0) / 3)
    assert float(rows["b/true"]["oracle4_coll"]) == 100.0
    # b has no noisy DQN runs with outcomes given here: its default outcomes [C, G] count
    assert float(rows["b/noisy"]["dqn4_coll"]) == 50.0
    assert float(rows["thesis"]["dqn4_safe"]) == 50.0
    assert rows["a/true"]["targets"] == "3" and rows["a/true"]["rules"] == "a"
    assert out.exists() and (tmp_path / "cal-detail.csv").exists()
    # the same report by its number in Paper D
    r = CliRunner().invoke(
        app,
        [
            "report",
            "--paper",
            "D",
            "--figure",
            "cal",
            "--db",
            db_url,
            "-e",
            str(exp),
            "-o",
            str(tmp_path / "again.png"),
            "-f",
            "csv",
        ],
    )
    assert r.exit_code == 0, r.output
    assert (tmp_path / "again.csv").read_text() == out.with_suffix(".csv").read_text()
    detail = list(csv.DictReader((tmp_path / "cal-detail.csv").open()))
    assert {(d["candidate"], d["agent"], d["n_cars"]) for d in detail} >= {
        ("a", "time-gap", "1"),
        ("b", "oracle-dqn", "4"),
    }


def test_calibration_report_needs_calibration_scenarios(db_url, tmp_path):
    exp = write_experiments(tmp_path, CAL_TOML.replace("calibrate-paperD]", "other]"))
    r = CliRunner().invoke(
        app, ["report", "--figure", "Dcal", "--db", db_url, "-e", str(exp), "-x", "other"]
    )
    assert r.exit_code != 0
