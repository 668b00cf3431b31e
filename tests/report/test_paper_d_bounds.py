"""The foresight-bounds report of the Paper D calibration (issue 9 round 5, `--figure Dbounds`):
per candidate, the bounds play the learned agents' evaluation episodes and sit beside the
thesis's rows."""

import csv

import pytest
from test_tables import write_experiments
from typer.testing import CliRunner

from tram.cli import app
from tram.report.paper_d import bounds
from tram.report.paper_d.calibration import OUTCOMES, TARGETS, total_variation
from tram.runner.plan import eval_seed
from tram.sim.paper_d.foresight import outcome_shares, play
from tram.sim.paper_d.params import IntersectionParams
from tram.store import open_store

TOML = """
[profiles.cal]
eval_episodes = 20
[scenarios.cal-a-1car]
env = "paperD"
params = { n_cars = 1 }
[scenarios.cal-a-4cars]
env = "paperD"
params = { n_cars = 4 }
[scenarios.cal-noyield-1car]
env = "paperD"
params = { n_cars = 1, p_yield = 0.0 }
[scenarios.cal-noyield-4cars]
env = "paperD"
params = { n_cars = 4, p_yield = 0.0 }
[agents.time-gap]
kind = "time_gap"
[experiments.calibrate-paperD-bounds]
agents = ["time-gap"]
scenarios = ["cal-a-1car", "cal-a-4cars", "cal-noyield-1car", "cal-noyield-4cars"]
seeds = [2]
profile = "cal"
"""


def _report(db_url, tmp_path, monkeypatch):
    monkeypatch.setattr(bounds, "EPISODES", 60)
    exp = write_experiments(tmp_path, TOML)
    open_store(db_url).close()  # the report reads no runs, but the database must exist
    out = tmp_path / "bounds.png"
    r = CliRunner().invoke(
        app, ["report", "--figure", "Dbounds", "--db", db_url, "-e", str(exp), "-o", str(out)]
    )
    assert r.exit_code == 0, r.output
    rows = {row["candidate"]: row for row in csv.DictReader(out.with_suffix(".csv").open())}
    return out, rows


def _shares(row, prefix):
    return {o: float(row[f"{prefix}_{o}"]) for o in OUTCOMES}


def test_bounds_replay_the_evaluation_episodes_of_the_experiments_first_seed(
    db_url, tmp_path, monkeypatch
):
    out, rows = _report(db_url, tmp_path, monkeypatch)
    assert out.exists()
    assert list(rows)[-1] == "thesis" and set(rows) == {"a", "noyield", "thesis"}
    for prefix, policy, n in (("fore4", "foresight", 4), ("pess1", "pessimist", 1)):
        direct = outcome_shares(play(IntersectionParams(n_cars=n), policy, 60, seed=eval_seed(2)))
        assert _shares(rows["a"], prefix) == pytest.approx(direct)
    tv = total_variation(_shares(rows["a"], "fore4"), TARGETS[0].shares)
    assert float(rows["a"]["oracle4_tv"]) == pytest.approx(tv)
    tvs = [float(rows[c]["oracle4_tv"]) for c in rows]
    assert tvs[:-1] == sorted(tvs[:-1]) and tvs[-1] == 0.0  # nearest first, then the thesis


def test_without_yielders_the_pessimist_is_foresight_and_neither_collides(
    db_url, tmp_path, monkeypatch
):
    _, rows = _report(db_url, tmp_path, monkeypatch)
    for n in ("1", "4"):
        fore, pess = _shares(rows["noyield"], "fore" + n), _shares(rows["noyield"], "pess" + n)
        assert fore == pess  # its one assumption, "every car takes way", is the truth
    for cand in ("a", "noyield"):
        for prefix in ("fore1", "fore4", "pess1", "pess4"):
            assert float(rows[cand][f"{prefix}_collision"]) == 0.0
    # the thesis row holds the targets under the bound each is compared with
    assert float(rows["thesis"]["fore4_safe_stop"]) == 14.45
    assert float(rows["thesis"]["pess4_collision"]) == 15.0


def test_bounds_report_needs_calibration_scenarios(db_url, tmp_path):
    exp = write_experiments(tmp_path, TOML.replace("cal-a-", "x-a-").replace("cal-noyield", "n"))
    open_store(db_url).close()
    r = CliRunner().invoke(app, ["report", "--figure", "Dbounds", "--db", db_url, "-e", str(exp)])
    assert r.exit_code != 0 and "no calibration scenarios" in r.output
