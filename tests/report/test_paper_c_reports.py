"""Paper C end to end at a tiny budget: `tram sweep` of Ensemble RPF and DQN on the Paper C
intersection, `tram eval --ood-speed`, then every `tram report --paper C` table and figure."""

from __future__ import annotations

import csv
import io
import math

import pytest
from typer.testing import CliRunner

from tram.cli import app

TOML = """
[profiles.tiny]
eval_episodes = 16
eval_batch = 16
train_env_steps = 480
train.rpf = { members = 3, num_envs = 8, learning_starts = 160, batch_size = 16, replay_size = 2_000, target_update = 50, grad_steps_per_env_step = 0.25, eval_every = 240, eval_episodes = 8, eval_batch = 8 }
train.dqn = { num_envs = 8, learning_starts = 160, eps_decay_steps = 400, replay_size = 2_000, target_update = 50, grad_steps_per_env_step = 0.25, eval_every = 240, eval_episodes = 8, eval_batch = 8 }
[scenarios.paperC]
env = "paperC"
[agents.rpf]
kind = "rpf"
paper_label = "Ensemble RPF"
[agents.dqn-c]
kind = "dqn"
params = { observation = "observed" }
train = { batch_size = 32, gamma = 0.99, huber = true, car_hidden = [32, 16], dueling = true, q_masking = true }
[experiments.paperC]
agents = ["rpf", "dqn-c"]
scenarios = ["paperC"]
seeds = [0, 1]
profile = "tiny"
thresholds = { c_v_safe = [0.2, inf] }
"""

PNG = b"\x89PNG"


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paperC")
    exp = tmp / "experiments.toml"
    exp.write_text(TOML)
    db = f"sqlite:///{tmp / 'results' / 'tram.db'}"
    run = CliRunner().invoke
    r = run(app, ["sweep", "paperC", "-e", str(exp), "--db", db, "--workers", "0"])
    assert r.exit_code == 0, r.output
    r = run(app, ["eval", "--ood-speed", "15,20", "-e", str(exp), "--db", db, "--workers", "0"])
    assert r.exit_code == 0, r.output
    return tmp, exp, db


def _report(swept, *args):
    _tmp, exp, db = swept
    return CliRunner().invoke(app, ["report", "--paper", "C", *args, "-e", str(exp), "--db", db])


def test_table_1_rows_per_threshold_with_value_summaries(swept, sql):
    _tmp, _exp, db = swept
    rows = dict(sql(db, "select kind, count(*) from runs where status = 'done' group by kind"))
    # 2 agents x 2 seeds trained; in distribution: rpf at 2 thresholds + dqn-c, then x 2 speeds
    assert rows == {"train": 4, "eval": 6 + 12}
    r = _report(swept, "--table", "1", "-f", "csv")
    assert r.exit_code == 0, r.output
    recs = list(csv.DictReader(io.StringIO(r.output)))
    by = {(x["agent"], x["thresholds"]): x for x in recs}
    assert set(by) == {("rpf", "c_v_safe=0.2"), ("rpf", "c_v_safe=inf"), ("dqn-c", "")}
    for x in recs:
        assert {"goal_pct", "collision_pct", "timeout_pct"} <= set(x)  # Paper C's outcomes
        assert "safe_stop_pct" not in x
        shares = sum(float(x[f"{o}_pct"]) for o in ("goal", "collision", "timeout"))
        assert shares == pytest.approx(100.0)
        assert int(x["episodes"]) == 32
    no_crit, crit = by[("rpf", "c_v_safe=inf")], by[("rpf", "c_v_safe=0.2")]
    assert float(no_crit["fallback_used_share_pct"]) == 0.0  # inf never falls back
    assert 0.0 <= float(crit["fallback_used_share_pct"]) <= 100.0
    assert float(crit["cv_max_mean"]) >= float(crit["cv_mean_mean"]) > 0
    assert by[("dqn-c", "")]["fallback_used_mean"] == ""  # the baseline reports no c_v
    r = _report(swept, "--table", "1")
    assert r.exit_code == 0 and "no criterion" in r.output and "fallback_used" in r.output


def test_learning_and_cv_figures(swept):
    tmp = swept[0]
    r = _report(swept, "--figure", "4", "-o", str(tmp / "fig4.png"))
    assert r.exit_code == 0, r.output
    assert (tmp / "fig4.png").read_bytes()[:4] == PNG
    with open(tmp / "fig4.csv") as f:
        recs = list(csv.DictReader(f))
    assert {x["agent"] for x in recs} == {"rpf", "dqn-c"}
    assert {int(x["step"]) for x in recs} == {240, 480}
    assert all(x["seeds"] == "2" and 0 <= float(x["goal_rate_mean"]) <= 1 for x in recs)
    r = _report(swept, "--figure", "5", "-o", str(tmp / "fig5.png"))
    assert r.exit_code == 0, r.output
    assert (tmp / "fig5.png").read_bytes()[:4] == PNG
    with open(tmp / "fig5.csv") as f:
        recs = list(csv.DictReader(f))
    for x in recs:  # percentile bands nest around the median
        p = [float(x[f"cv_p{q}_mean"]) for q in ("01", "10", "50", "90", "99")]
        assert p == sorted(p) and p[0] >= 0


def test_ood_figure_and_episode_figures(swept):
    tmp = swept[0]
    r = _report(swept, "--figure", "7", "-o", str(tmp / "fig7.png"))
    assert r.exit_code == 0, r.output
    with open(tmp / "fig7.csv") as f:
        recs = list(csv.DictReader(f))
    assert {float(x["ood_speed"]) for x in recs} == {15.0, 20.0}
    labels = {x["label"] for x in recs}
    assert labels == {"rpf, no criterion", "rpf, c_v<0.2", "dqn-c"}
    for x in recs:
        assert int(x["episodes"]) == 32 and int(x["seeds"]) == 2
        fb = x["fallback_pct"]
        if x["agent"] == "dqn-c":
            assert fb == ""
        elif "without" in x["label"]:
            assert float(fb) == 0.0
    r = _report(swept, "--figure", "8", "-o", str(tmp / "fig8.png"))
    assert r.exit_code == 0, r.output
    with open(tmp / "fig8.csv") as f:
        recs = list(csv.DictReader(f))
    assert {x["policy"] for x in recs} == {"without criterion", "c_v_safe = 0.2"}
    assert all(x["fallback"] == "0" for x in recs if x["policy"] == "without criterion")
    crit = [x for x in recs if x["policy"] != "without criterion"]
    # a_safe exactly where no action was confident (c_v of the chosen action >= c_v_safe)
    assert all((x["fallback"] == "1") == (float(x["cv_chosen"]) >= 0.2) for x in crit)
    assert (tmp / "fig8.png").read_bytes()[:4] == PNG
    r = _report(swept, "--figure", "6", "-o", str(tmp / "fig6.png"))
    if r.exit_code == 0:
        with open(tmp / "fig6.csv") as f:
            recs = list(csv.DictReader(f))
        assert all(float(x["t_to_end"]) < 0 for x in recs)
        assert not math.isnan(float(recs[-1]["cv_chosen"]))
    else:  # a tiny budget may have no in-distribution collision without the criterion
        assert r.exit_code == 2 and "no in-distribution collision" in r.output, r.output
