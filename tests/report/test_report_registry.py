"""Reports keyed per paper, built from the runs of one experiment's plan only."""

import csv
import io

import pandas as pd
import pytest
from test_tables import PLAN_TOML, record_plan, write_experiments
from typer.testing import CliRunner

from tram.cli import app
from tram.errors import TramError
from tram.report import registry

run = CliRunner().invoke

GAP_TOML = PLAN_TOML.replace('kind = "always_take_way"', 'kind = "time_gap"')


def csv_rows(output: str) -> list[dict]:
    return [r for r in csv.DictReader(io.StringIO(output)) if r["source"] == "ours"]


def report_csv(db_url, exp, *args) -> list[dict]:
    r = run(app, ["report", "--table", "3", "--db", db_url, "-e", str(exp), "-f", "csv", *args])
    assert r.exit_code == 0, r.output
    return csv_rows(r.output)


def test_two_configs_of_the_same_agent_name_are_never_pooled(db_url, tmp_path):
    exp = write_experiments(tmp_path, GAP_TOML)
    old = record_plan(db_url, exp, "paperD", {"oracle": ["goal"] * 4})
    # The same agent name with another param: new keys, swept again.
    exp.write_text(
        GAP_TOML.replace('kind = "time_gap"', 'kind = "time_gap"\nparams = { margin = 3.0 }')
    )
    new = record_plan(db_url, exp, "paperD", {"oracle": ["collision"] * 4})
    assert {j.key for j in old}.isdisjoint(j.key for j in new)
    (row,) = report_csv(db_url, exp)
    assert row["episodes"] == "4"  # not 8: only the current config's runs
    assert float(row["collision_pct"]) == 100.0 and float(row["goal_pct"]) == 0.0
    assert row["run_keys"] == new[0].key[:12]
    # The older config is still reachable: as the plan of the file that defines it.
    exp.write_text(GAP_TOML)
    (row,) = report_csv(db_url, exp)
    assert float(row["goal_pct"]) == 100.0 and row["run_keys"] == old[0].key[:12]


def test_experiment_and_profile_select_the_plan(db_url, tmp_path):
    text = (
        GAP_TOML
        + """
[profiles.big]
eval_episodes = 6
[experiments.other]
agents = ["oracle"]
scenarios = ["paperD-4cars"]
seeds = [1]
profile = "quick"
"""
    )
    exp = write_experiments(tmp_path, text)
    mine = record_plan(db_url, exp, "paperD", {"oracle": ["goal"] * 4})
    other = record_plan(db_url, exp, "other", {"oracle": ["deadlock"] * 4})
    big = record_plan(db_url, exp, "paperD", {"oracle": ["safe_stop"] * 6}, profile="big")
    (row,) = report_csv(db_url, exp)  # default: the experiment that defines Table 3 (paperD)
    assert row["run_keys"] == mine[0].key[:12] and row["profile"] == "quick"
    (row,) = report_csv(db_url, exp, "--experiment", "other")
    assert row["run_keys"] == other[0].key[:12] and float(row["deadlock_pct"]) == 100.0
    (row,) = report_csv(db_url, exp, "--profile", "big")
    assert row["run_keys"] == big[0].key[:12] and row["episodes"] == "6"
    assert row["profile"] == "big"
    r = run(app, ["report", "--table", "3", "--db", db_url, "-e", str(exp), "-x", "nope"])
    assert r.exit_code == 2 and "unknown experiment 'nope'" in r.output


def test_table_3_is_paper_d_table_3_by_every_name(db_url, tmp_path):
    exp = write_experiments(tmp_path, PLAN_TOML)
    record_plan(db_url, exp, "paperD", {"oracle": ["goal", "collision"]})
    outs = []
    for args in (["--table", "3"], ["--paper", "D", "--table", "3"], ["--table", "D3"]):
        r = run(app, ["report", *args, "--db", db_url, "-e", str(exp), "-f", "md"])
        assert r.exit_code == 0, r.output
        outs.append(r.output)
    assert outs[0] == outs[1] == outs[2] and "Paper D Table 3" in outs[0]
    assert "runs of experiment paperD's plan (profile quick) only" in outs[0]
    r = run(app, ["report", "--paper", "Q", "--table", "3", "-e", str(exp)])
    assert r.exit_code == 2 and "no reports of paper 'Q'" in r.output
    r = run(app, ["report", "--figure", "3", "-e", str(exp)])
    assert r.exit_code == 2 and "unknown figure '3' of paper D" in r.output
    with pytest.raises(TramError, match="valid: 3, 4"):
        registry.find_report("D", "table", "7")


def test_terminal_report_names_unknown_outcomes_and_shows_episode_values(db_url, tmp_path):
    exp = write_experiments(tmp_path, PLAN_TOML)
    record_plan(
        db_url,
        exp,
        "paperD",
        {"oracle": ["goal", "goal", "teleported", "collision"]},
        values={"oracle": {"fallback_used": [1.0, 0.0, 0.0, 0.0]}},
    )
    r = run(app, ["report", "--table", "3", "--db", db_url, "-e", str(exp)])
    assert r.exit_code == 0, r.output
    assert "unknown outcome 'teleported': 1 episodes" in r.output
    assert "fallback_used" in r.output and "25.00" in r.output


def test_a_paper_registers_a_figure_without_touching_the_cli(db_url, tmp_path, monkeypatch):
    exp = write_experiments(tmp_path, PLAN_TOML)
    jobs = record_plan(db_url, exp, "paperD", {"oracle": ["goal"]})
    seen = {}

    def build(ctx):
        seen.update(experiment=ctx.experiment, keys=ctx.eval_keys("paperD-4cars"))
        path = tmp_path / "c4.png"
        path.write_bytes(b"\x89PNG")
        frame = pd.DataFrame(
            {
                "speed": [10.0, 20.0],
                "seeds": [1, 1],
                "episodes": [1, 1],
                "collision_pct": [0.0, 5.0],
                "success_time_s": [9.0, 8.0],
            }
        )
        return registry.FigureReport(path, frame, "speed")

    registry.reports()  # the built-in providers first
    spec = registry.ReportSpec("C", "4", "figure", "Paper C Fig. 4: test figure", "paperD", build)
    monkeypatch.setitem(registry.REPORTS, "figure:C4", spec)
    r = run(
        app,
        ["report", "--paper", "C", "--figure", "4", "--db", db_url, "-e", str(exp), "-f", "csv"],
    )
    assert r.exit_code == 0, r.output
    assert seen == {"experiment": "paperD", "keys": {j.key for j in jobs}}
    assert "speed,seeds,episodes,collision_pct" in r.output
    assert (tmp_path / "c4.csv").exists()  # the numbers beside the figure
    r = run(app, ["report", "--list"], terminal_width=200)
    assert r.exit_code == 0
    text = r.output
    assert text.index("Paper C") < text.index("--paper C --figure 4") < text.index("Paper D")
    assert text.index("Paper D") < text.index("--table 3")
