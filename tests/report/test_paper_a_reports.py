"""Paper A end to end at a tiny budget: `tram sweep` of the DRQN, the DQN and the DRQN's
ablations on the STG intersection (single crossing; DRQN and DQN on the double one too), then
every `tram report --paper A` table and figure, each number checked against what the stored
runs give directly (episodes for the results table, metrics for the learning curves)."""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections import defaultdict

import cli_helpers
import pytest

from tram.report.stats import wilson_interval

TOML = """
[profiles.tiny]
eval_episodes = 12
eval_batch = 12
train_env_steps = 320
seed_group = 2
train.dqn = { num_envs = 8, learning_starts = 160, eps_decay_steps = 240, replay_size = 2_000, target_update = 20, grad_steps_per_env_step = 0.125, eval_every = 160, eval_episodes = 8, eval_batch = 8 }
[scenarios.paperA-single]
env = "stg"
params = { crossings = 1 }
[scenarios.paperA-double]
env = "stg"
params = { crossings = 2 }
[agents.drqn-a]
kind = "stg_drqn"
paper_label = "DRQN"
train = { car_ego_dim = 4 }
[agents.dqn-a]
kind = "stg_dqn"
paper_label = "DQN"
train = { car_ego_dim = 4 }
[agents.drqn-a-noreplay]
kind = "stg_drqn"
paper_label = "DRQN, no replay"
train = { car_ego_dim = 4, experience_replay = false }
[agents.drqn-a-nodropout]
kind = "stg_drqn"
paper_label = "DRQN, no dropout"
train = { car_ego_dim = 4, dropout = 0.0 }
[agents.drqn-a-fc]
kind = "stg_drqn"
paper_label = "DRQN, fully connected"
train = { car_ego_dim = 4, shared = false }
[experiments.paperA]
agents = ["drqn-a", "dqn-a", "drqn-a-noreplay", "drqn-a-nodropout", "drqn-a-fc"]
scenarios = ["paperA-single"]
seeds = [0, 1]
profile = "tiny"
include = ["paperA-double"]
[experiments.paperA-double]
agents = ["drqn-a", "dqn-a"]
scenarios = ["paperA-double"]
seeds = [0, 1]
profile = "tiny"
"""
LABELS = {
    "drqn-a": "DRQN",
    "dqn-a": "DQN",
    "drqn-a-noreplay": "DRQN, no replay",
    "drqn-a-nodropout": "DRQN, no dropout",
    "drqn-a-fc": "DRQN, fully connected",
}
PNG = b"\x89PNG"


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paperA")
    exp, url, _ = cli_helpers.sweep_once(tmp, TOML, "paperA")
    return tmp, exp, url


def _report(swept, *args):
    _tmp, exp, url = swept
    return cli_helpers.tram("report", "--paper", "A", *args, "-e", exp, "--db", url, columns=120)


def _num(text: str) -> float:
    return math.nan if text == "" else float(text)


def _close(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-9)


def _sd(values: list[float]) -> float:
    values = [v for v in values if not math.isnan(v)]
    return statistics.stdev(values) if len(values) > 1 else math.nan


def _mean(values: list[float]) -> float:
    values = [v for v in values if not math.isnan(v)]
    return statistics.fmean(values) if values else math.nan


def _curves(sql, url):
    """(agent, scenario) -> {train key: {step: {metric: value}}} from the metrics table."""
    out: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(dict)))
    for agent, scenario, key, step, name, value in sql(
        url,
        "select r.agent, r.scenario, r.key, m.step, m.name, m.value from metrics m "
        "join runs r on r.key = m.run_key where r.kind = 'train' and r.status = 'done'",
    ):
        out[(agent, scenario)][key][step][name] = math.nan if value is None else value
    return out


def _ctr(m: dict) -> float:
    fail = 1.0 - m["success_rate"]
    return m["collision_rate"] / fail if fail > 1e-12 else math.nan


def test_results_table_equals_the_stored_episodes_and_curves(swept, sql):
    _tmp, _exp, url = swept
    kinds = dict(sql(url, "select kind, count(*) from runs where status = 'done' group by kind"))
    assert kinds == {"train": 14, "eval": 14}  # (5 single + 2 double agents) x 2 seeds
    r = _report(swept, "--table", "1", "-f", "csv")
    assert r.exit_code == 0, r.output
    recs = list(csv.DictReader(io.StringIO(r.stdout)))
    assert {x["source"] for x in recs} == {"ours"}  # the paper's values are a column, not rows
    got = {(x["scenario"], x["agent"], x["metric"]): x for x in recs}
    expected_cells = {("paperA-single", lab) for lab in LABELS.values()} | {
        ("paperA-double", "DRQN"),
        ("paperA-double", "DQN"),
    }
    assert {(s, a) for s, a, _ in got} == expected_cells
    # the stored episodes of each agent's evaluations, per run
    episodes: dict = defaultdict(lambda: defaultdict(list))
    for agent, scenario, key, outcome, ret in sql(
        url,
        "select r.agent, r.scenario, r.key, e.outcome, e.episode_return from episodes e "
        "join runs r on r.key = e.run_key where r.kind = 'eval' and r.status = 'done'",
    ):
        episodes[(agent, scenario)][key].append((outcome, ret))
    curves = _curves(sql, url)
    for (agent, scenario), runs in episodes.items():
        label = LABELS[agent]
        cell = {m: got[(scenario, label, m)] for s, a, m in got if (s, a) == (scenario, label)}
        assert len(cell) == 8
        every = [e for eps in runs.values() for e in eps]
        n = len(every)
        assert n == 2 * 12
        for outcome in ("success", "collision", "timeout"):
            row = cell[f"{outcome} %"]
            k = sum(o == outcome for o, _ in every)
            lo, hi = wilson_interval(k, n)
            per_seed = [sum(o == outcome for o, _ in eps) / len(eps) for eps in runs.values()]
            assert _close(_num(row["value"]), 100 * k / n)
            assert _close(_num(row["lo"]), 100 * lo) and _close(_num(row["hi"]), 100 * hi)
            assert _close(_num(row["sd"]), 100 * _sd(per_seed))
            assert int(row["n"]) == n and int(row["seeds"]) == 2
        failures = [o for o, _ in every if o != "success"]
        ctr = cell["CTR %"]
        assert int(ctr["n"]) == len(failures)
        if failures:
            k = failures.count("collision")
            assert _close(_num(ctr["value"]), 100 * k / len(failures))
            lo, hi = wilson_interval(k, len(failures))
            assert _close(_num(ctr["lo"]), 100 * lo) and _close(_num(ctr["hi"]), 100 * hi)
        ret = cell["return"]
        assert _close(_num(ret["value"]), statistics.fmean(r for _, r in every))
        assert _close(
            _num(ret["sd"]), _sd([statistics.fmean(r for _, r in e) for e in runs.values()])
        )
        # the best evaluation of each training: the first with the highest success rate
        bests = []
        for steps in curves[(agent, scenario)].values():
            top = max(m["success_rate"] for m in steps.values())
            bests.append(next(steps[s] for s in sorted(steps) if steps[s]["success_rate"] == top))
        assert len(bests) == 2
        assert _close(
            _num(cell["best success %"]["value"]), 100 * _mean([b["success_rate"] for b in bests])
        )
        assert _close(_num(cell["best CTR %"]["value"]), 100 * _mean([_ctr(b) for b in bests]))
        assert _close(_num(cell["best return"]["value"]), _mean([b["mean_return"] for b in bests]))
    # the thesis's values, labelled, beside the rows of the agents it reports
    paper = {(s, a, m): _num(x["paper: value"]) for (s, a, m), x in got.items()}
    for scenario in ("paperA-single", "paperA-double"):
        assert paper[(scenario, "DRQN", "success %")] == 97.2
        assert paper[(scenario, "DRQN", "collision %")] == 0.85
        assert paper[(scenario, "DRQN", "best CTR %")] == 40.0
        assert paper[(scenario, "DQN", "success %")] == 87.5
        assert math.isnan(paper[(scenario, "DQN", "return")])
    assert paper[("paperA-single", "DRQN, no replay", "best success %")] == 53.0
    assert paper[("paperA-single", "DRQN, no dropout", "best CTR %")] == 90.0
    assert math.isnan(paper[("paperA-single", "DRQN, fully connected", "best success %")])
    # one scenario, and the terminal and Markdown forms
    r = _report(swept, "--table", "1", "-f", "csv", "--scenario", "paperA-double")
    assert r.exit_code == 0, r.output
    assert {x["scenario"] for x in csv.DictReader(io.StringIO(r.stdout))} == {"paperA-double"}
    r = _report(swept, "--table", "1")
    assert r.exit_code == 0 and "paper: value" in r.output and "every 160 env steps" in r.output
    r = _report(swept, "--table", "1", "-f", "md")
    assert r.exit_code == 0 and "| scenario | agent | metric |" in r.output


FIGURES = {
    "4": (("drqn-a", "drqn-a-noreplay"), ("success_rate", "ctr")),
    "5": (("drqn-a", "drqn-a-nodropout"), ("success_rate", "ctr")),
    "6": (("drqn-a", "dqn-a"), ("success_rate", "collision_rate")),
    "7": (("drqn-a", "drqn-a-fc"), ("success_rate",)),
}


@pytest.mark.parametrize("number", sorted(FIGURES))
def test_learning_curve_figures_equal_the_stored_metrics(swept, sql, number):
    tmp, _exp, url = swept
    agents, metrics = FIGURES[number]
    png = tmp / f"fig{number}.png"
    r = _report(swept, "--figure", number, "-o", png)
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:4] == PNG
    with open(png.with_suffix(".csv")) as f:
        recs = list(csv.DictReader(f))
    single = {x["agent"] for x in recs if x["scenario"] == "paperA-single"}
    assert single == set(agents)
    # the double crossing has the DRQN and the DQN only
    double = {x["agent"] for x in recs if x["scenario"] == "paperA-double"}
    assert double == set(agents) & {"drqn-a", "dqn-a"}
    curves = _curves(sql, url)
    for x in recs:
        runs = curves[(x["agent"], x["scenario"])]
        step = int(x["step"])
        at = [steps[step] for steps in runs.values()]
        assert int(x["seeds"]) == len(at) == 2
        assert x["label"] == LABELS[x["agent"]]
        for metric in (*metrics, "train_episodes", "mean_return"):
            values = [_ctr(m) if metric == "ctr" else m[metric] for m in at]
            assert _close(_num(x[f"{metric}_mean"]), _mean(values)), (metric, x)
            assert _close(_num(x[f"{metric}_sd"]), _sd(values)), (metric, x)
    assert {int(x["step"]) for x in recs} == {160, 320}


def test_scenario_option_and_errors(swept):
    tmp = swept[0]
    r = _report(swept, "--figure", "6", "--scenario", "paperA-double", "-o", tmp / "f6d.png")
    assert r.exit_code == 0, r.output
    with open(tmp / "f6d.csv") as f:
        assert {x["scenario"] for x in csv.DictReader(f)} == {"paperA-double"}
    r = _report(swept, "--figure", "4", "--scenario", "nowhere", "-o", tmp / "x.png")
    assert r.exit_code == 2 and "unknown scenario 'nowhere'" in r.output
    r = cli_helpers.tram("report", "--list")
    assert r.exit_code == 0
    for rid in ("A1", "A4", "A5", "A6", "A7"):
        assert rid in r.output
