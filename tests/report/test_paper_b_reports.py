"""Paper B end to end at a tiny budget: `tram sweep` of DRQN + SM and DRQN + MPC on the single
crossing and double crossings, then `tram report --paper B` Table 1, Figs. 6-7 and the
episodes to converge, each number checked against what the stored runs give directly; and the
runs' provenance names the planner's packages."""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from collections import defaultdict

import cli_helpers
import pandas as pd
import pytest

from tram.report.paper_b.data import PAPER, episodes_to_converge
from tram.report.stats import wilson_interval

TOML = """
[profiles.tiny]
eval_episodes = 12
eval_batch = 12
train_env_steps = 320
seed_group = 2
train.dqn = { num_envs = 8, learning_starts = 160, eps_decay_steps = 240, replay_size = 2_000, target_update = 20, grad_steps_per_env_step = 0.125, eval_every = 160, eval_episodes = 8, eval_batch = 8 }
[scenarios.paperB-sm-single]
env = "stg_b"
params = { ego_controller = "sliding_mode", crossings = 1 }
[scenarios.paperB-sm-double-4]
env = "stg_b"
params = { ego_controller = "sliding_mode", crossings = 2, d_cross = 4.0 }
[scenarios.paperB-sm-double-8]
env = "stg_b"
params = { ego_controller = "sliding_mode", crossings = 2, d_cross = 8.0 }
[scenarios.paperB-mpc-single]
env = "stg_b"
params = { ego_controller = "mpc", crossings = 1 }
[scenarios.paperB-mpc-double-4]
env = "stg_b"
params = { ego_controller = "mpc", crossings = 2, d_cross = 4.0 }
[agents.drqn-b-sm]
kind = "stg_drqn"
paper_label = "SM"
train = { q_masking = true }
[agents.drqn-b-mpc]
kind = "stg_drqn"
paper_label = "MPC"
train = { q_masking = true }
[experiments.paperB-sm]
agents = ["drqn-b-sm"]
scenarios = ["paperB-sm-single", "paperB-sm-double-4", "paperB-sm-double-8"]
seeds = [0, 1]
profile = "tiny"
[experiments.paperB-mpc]
agents = ["drqn-b-mpc"]
scenarios = ["paperB-mpc-single", "paperB-mpc-double-4"]
seeds = [0, 1]
profile = "tiny"
[experiments.paperB]
include = ["paperB-sm", "paperB-mpc"]
profile = "tiny"
"""
PNG = b"\x89PNG"
PLACE = {
    "paperB-sm-single": ("SM", ["single"]),
    "paperB-sm-double-4": ("SM", ["double", "double 4 m"]),
    "paperB-sm-double-8": ("SM", ["double", "double 8 m"]),
    "paperB-mpc-single": ("MPC", ["single"]),
    "paperB-mpc-double-4": ("MPC", ["double", "double 4 m"]),
}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paperB")
    exp, url, _ = cli_helpers.sweep_once(tmp, TOML, "paperB")
    return tmp, exp, url


def _report(swept, *args):
    _tmp, exp, url = swept
    return cli_helpers.tram("report", "--paper", "B", *args, "-e", exp, "--db", url, columns=140)


def _num(text: str) -> float:
    return math.nan if text == "" else float(text)


def test_table_1_equals_the_stored_episodes(swept, sql):
    _tmp, _exp, url = swept
    r = _report(swept, "--table", "1", "-f", "csv")
    assert r.exit_code == 0, r.output
    recs = [x for x in csv.DictReader(io.StringIO(r.stdout)) if x.get("source", "ours") == "ours"]
    got = {(x["agent"], x["crossing"], x["metric"]): x for x in recs}
    # the stored episodes of every evaluation, grouped as the table groups them
    groups: dict = defaultdict(list)
    for scenario, seed, outcome, values in sql(
        url,
        'select r.scenario, r.seed, e.outcome, e."values" from episodes e '
        "join runs r on r.key = e.run_key where r.kind = 'eval' and r.status = 'done'",
    ):
        controller, rows = PLACE[scenario]
        plans = (
            json.loads(values)["infeasible_plans"]
            if isinstance(values, str)
            else values["infeasible_plans"]
        )
        for row in rows:
            groups[(controller, row)].append((seed, outcome, float(plans)))
    assert {(c, w) for c, w, _m in got} == set(groups)
    for (controller, row), eps in groups.items():
        n = len(eps)
        assert n == 2 * 12 * (2 if row == "double" and controller == "SM" else 1)
        wins = sum(o == "success" for _s, o, _p in eps)
        cell = got[(controller, row, "success %")]
        assert _num(cell["value"]) == pytest.approx(100 * wins / n)
        lo, hi = wilson_interval(wins, n)
        assert _num(cell["lo"]) == pytest.approx(100 * lo)
        assert _num(cell["hi"]) == pytest.approx(100 * hi)
        per_seed = defaultdict(list)
        for s, o, _p in eps:
            per_seed[s].append(o == "success")
        sd = statistics.stdev([100 * sum(v) / len(v) for v in per_seed.values()])
        assert _num(cell["sd"]) == pytest.approx(sd, abs=1e-9)
        fails = [o for _s, o, _p in eps if o in ("collision", "timeout")]
        ctr = got[(controller, row, "CTR %")]
        if fails:
            assert _num(ctr["value"]) == pytest.approx(100 * fails.count("collision") / len(fails))
            assert int(ctr["n"]) == len(fails)
        else:
            assert math.isnan(_num(ctr["value"]))
        plans = got[(controller, row, "infeasible / episode")]
        assert _num(plans["value"]) == pytest.approx(statistics.fmean(p for *_x, p in eps))
        if controller == "SM":
            assert _num(plans["value"]) == 0.0  # no plan, never infeasible
        for metric in ("success %", "CTR %"):
            paper = _num(got[(controller, row, metric)]["paper: value"])
            want = PAPER.get((controller, row, metric), math.nan)
            assert (math.isnan(paper) and math.isnan(want)) or paper == want
    assert _num(got[("MPC", "double", "success %")]["paper: value"]) == 95.2
    plain = _report(swept, "--table", "1")
    assert plain.exit_code == 0 and "paper" in plain.output and "MPC" in plain.output


def test_runs_record_the_planners_packages(swept, sql):
    _tmp, _exp, url = swept
    rows = sql(url, "select scenario, packages from runs where status = 'done'")
    assert rows
    for _scenario, packages in rows:
        for name in ("cvxpy", "clarabel", "numba"):
            assert name in packages


def test_figures_6_7_and_convergence(swept, sql, tmp_path):
    _tmp, _exp, url = swept
    for number in ("6", "7"):
        out = tmp_path / f"fig{number}.png"
        r = _report(swept, "--figure", number, "--output", out)
        assert r.exit_code == 0, r.output
        assert out.read_bytes()[:4] == PNG
    r = _report(swept, "--table", "conv", "-f", "csv")
    assert r.exit_code == 0, r.output
    recs = [x for x in csv.DictReader(io.StringIO(r.stdout)) if x.get("source", "ours") == "ours"]
    assert {x["agent"] for x in recs} == {"SM", "MPC"}
    # recompute each controller's mean from the stored learning curves
    curves: dict = defaultdict(lambda: defaultdict(dict))
    for scenario, key, step, name, value in sql(
        url,
        "select r.scenario, r.key, m.step, m.name, m.value from metrics m join runs r "
        "on r.key = m.run_key where r.kind = 'train' and r.status = 'done' and "
        "r.scenario like '%single' and m.name in ('success_rate', 'train_episodes')",
    ):
        curves[(scenario, key)][step][name] = value
    for x in recs:
        scenario = x["scenario"]
        per_run = [
            episodes_to_converge(pd.DataFrame([{"step": s, **m} for s, m in by_step.items()]))
            for (sc, _k), by_step in curves.items()
            if sc == scenario
        ]
        assert _num(x["episodes"]) == pytest.approx(statistics.fmean(per_run))
        assert _num(x["paper: value"]) == {"MPC": 1e4, "SM": 4e4}[x["agent"]]


def test_convergence_rule_by_hand():
    # success rates whose trailing means of 3 are 0.2, 0.35, 0.5, 0.733, 0.867, 0.9; final
    # 0.9: the 5th is 0.033 off, so only the 6th (600 episodes) is within 0.02 for good
    curve = pd.DataFrame(
        {
            "step": range(6),
            "success_rate": [0.2, 0.5, 0.8, 0.9, 0.9, 0.9],
            "train_episodes": [100, 200, 300, 400, 500, 600],
        }
    )
    assert episodes_to_converge(curve) == 600
    early = curve.assign(success_rate=[0.2, 0.9, 0.9, 0.9, 0.9, 0.9])
    # trailing means 0.2, 0.55, 0.667, 0.9, 0.9, 0.9: within 0.02 of 0.9 from the 4th on
    assert episodes_to_converge(early) == 400
