"""Beyond Paper C, end to end at a tiny budget: `c_v_safe = auto` resolved per checkpoint and
stored with the run, the AUROC of c_v against each OOD speed (recomputed from the stored
scores), and the collision/timeout trade-off figure."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from tram.cli import app
from tram.report.auroc import auroc

TOML = """
[profiles.tiny]
eval_episodes = 12
eval_batch = 12
train_env_steps = 480
train.rpf = { members = 3, num_envs = 8, learning_starts = 160, batch_size = 16, replay_size = 2_000, target_update = 50, grad_steps_per_env_step = 0.25, eval_every = 480, eval_episodes = 4, eval_batch = 4 }
[scenarios.paperC]
env = "paperC"
[agents.rpf]
kind = "rpf"
[experiments.paperC]
agents = ["rpf"]
scenarios = ["paperC"]
seeds = [0, 1]
profile = "tiny"
thresholds = { c_v_safe = [0.2, inf, "auto"] }
"""

EVAL = ["eval", "--ood-speed", "20", "--cv-safe", "inf,auto", "-f", "csv"]


def test_auroc_by_hand():
    # pairs (pos > neg) + ties / 2: 0.25 beats 2, 0.3 beats 2 and ties 1, 0.5 beats 3 -> 7.5 / 9
    assert auroc([0.1, 0.2, 0.3], [0.25, 0.3, 0.5]) == pytest.approx(7.5 / 9)
    assert auroc([1, 2], [3, 4]) == 1.0 and auroc([3, 4], [1, 2]) == 0.0
    assert auroc([1, 1], [1, 1]) == 0.5
    assert math.isnan(auroc([], [1.0]))


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("beyondC")
    exp = tmp / "experiments.toml"
    exp.write_text(TOML)
    db = f"sqlite:///{tmp / 'results' / 'tram.db'}"
    run = CliRunner().invoke
    r = run(app, ["sweep", "paperC", "-e", str(exp), "--db", db, "--workers", "0"])
    assert r.exit_code == 0, r.output
    r = run(app, [*EVAL, "-e", str(exp), "--db", db, "--workers", "0"])
    assert r.exit_code == 0, r.output
    return tmp, exp, db, r.stdout


def _pairwise(neg, pos) -> float:  # the definition, O(n m): the test's own computation
    neg, pos = np.asarray(neg)[None, :], np.asarray(pos)[:, None]
    return float(((pos > neg) + 0.5 * (pos == neg)).mean())


def test_auto_resolves_per_checkpoint_and_is_stored(done, sql):
    from tram.agents.ensemble.agent import RPFAgent
    from tram.agents.ensemble.calibration import CALIBRATION_SEED_OFFSET, threshold_from_sample
    from tram.contract.rollout import evaluate
    from tram.runner.plan import eval_seed
    from tram.sim.paper_c.kind import PAPER_C

    tmp, _exp, db, _out = done
    rows = sql(
        db,
        "select key, seed, thresholds, summary, config from runs where kind = 'eval' "
        "and thresholds like '%c_v_safe_auto%'",
    )
    assert len(rows) == 4  # 2 seeds x (in distribution, 20 m/s)
    by_seed: dict[int, set] = {}
    for _key, seed, thr, summary, config in rows:
        thr, summary, config = json.loads(thr), json.loads(summary), json.loads(config)
        assert thr == {"c_v_safe_auto": 99.0, "c_v_safe_auto_episodes": 12.0}
        got = summary["resolved_thresholds"]
        assert got["percentile"] == 99.0 and got["episodes"] == 12
        assert got["episode_seed"] == config["episode_seed"] + CALIBRATION_SEED_OFFSET
        by_seed.setdefault(seed, set()).add(got["c_v_safe"])
    # the threshold belongs to the checkpoint: the same in and out of distribution
    assert all(len(v) == 1 for v in by_seed.values())
    # ... and is the 99th percentile of the calibration episodes' chosen c_v, recomputed here
    (ckpt,) = sql(
        db,
        "select c.path from checkpoints c join runs r on r.key = c.run_key "
        "where r.kind = 'train' and r.seed = 0",
    )[0:1]
    agent = RPFAgent.load(tmp / "results" / "checkpoints" / ckpt[0], c_v_safe=math.inf)
    agent.record_steps = True
    params, seed = PAPER_C.resolve({}), eval_seed(0) + CALIBRATION_SEED_OFFSET
    evaluate(agent, lambda n: PAPER_C.make_vec(params, n, seed, "observed"), 12, batch_size=12)
    expected = threshold_from_sample(agent.chosen_cv(12), 99)
    assert list(by_seed[0]) == [pytest.approx(expected)]
    assert by_seed[0] != by_seed[1]  # per checkpoint


def test_resolved_value_in_show_and_eval_table(done, sql):
    _tmp, _exp, db, out = done
    key, summary = sql(
        db, "select key, summary from runs where thresholds like '%c_v_safe_auto%' limit 1"
    )[0]
    value = json.loads(summary)["resolved_thresholds"]["c_v_safe"]
    r = CliRunner().invoke(app, ["show", key[:16], "--db", db])
    assert r.exit_code == 0 and "resolved_thresholds" in r.output
    assert f"{value}" in r.output
    recs = list(csv.DictReader(io.StringIO(out)))
    auto = [x for x in recs if "auto" in x["thresholds"]]
    assert len(auto) == 1 and f"{value:.3g}" in auto[0]["thresholds"]
    assert float(auto[0]["c_v_safe_resolved_mean"]) > 0


def test_second_identical_eval_recomputes_nothing(done, sql):
    _tmp, exp, db, out = done
    before = sql(db, "select key, ended_at from runs order by key")
    r = CliRunner().invoke(app, [*EVAL, "-e", str(exp), "--db", db, "--workers", "0"])
    assert r.exit_code == 0, r.output
    assert "0 ran" in r.stderr
    assert sql(db, "select key, ended_at from runs order by key") == before
    assert r.stdout == out


def test_auroc_column_is_recomputed_from_the_stored_scores(done, sql):
    _tmp, _exp, db, out = done
    (row,) = [x for x in csv.DictReader(io.StringIO(out)) if x["thresholds"] == "c_v_safe=inf"]
    runs = sql(db, "select key, seed, config from runs where kind = 'eval'")
    cfg = {k: (s, json.loads(c)) for k, s, c in runs}

    def scores(key):
        n = cfg[key][1]["episodes"]
        got = sql(
            db, f"select step, value from metrics where run_key = '{key}' and name = 'cv_chosen'"
        )
        return [v for st, v in got if st < n]

    per_seed = []
    for seed in (0, 1):
        ood = [
            k
            for k, (s, c) in cfg.items()
            if s == seed
            and c["thresholds"] == {"c_v_safe": math.inf}
            and c.get("eval_overrides") == {"ood_speed": 20.0}
        ]
        ind = [
            k
            for k, (s, c) in cfg.items()
            if s == seed
            and c["thresholds"] == {"c_v_safe": math.inf}
            and not c.get("eval_overrides")
        ]
        assert len(ood) == len(ind) == 1
        neg, pos = scores(ind[0]), scores(ood[0])
        assert len(neg) > 12 and len(pos) > 12  # every decision of 12 episodes
        per_seed.append(_pairwise(neg, pos))
    assert float(row["cv_auroc"]) == pytest.approx(np.mean(per_seed))
    assert float(row["cv_auroc_seed_sd"]) == pytest.approx(np.std(per_seed, ddof=1))


def test_fig7_csv_and_the_tradeoff_figure(done):
    tmp, exp, db, _out = done
    run = CliRunner().invoke
    out = tmp / "fig7.png"
    r = run(
        app, ["report", "--paper", "C", "--figure", "7", "-o", str(out), "-e", str(exp), "--db", db]
    )
    assert r.exit_code == 0, r.output
    recs = list(csv.DictReader(open(out.with_suffix(".csv"))))
    inf = [x for x in recs if x["label"] == "rpf, no criterion"]
    assert inf and all(0.0 <= float(x["cv_auroc"]) <= 1.0 for x in inf)
    auto = [x for x in recs if "auto" in x["label"]]
    assert auto and all(x["c_v_safe_resolved"] for x in auto)

    out = tmp / "tradeoff.pdf"
    r = run(
        app,
        [
            "report",
            "--paper",
            "C",
            "--figure",
            "tradeoff",
            "-o",
            str(out),
            "-e",
            str(exp),
            "--db",
            db,
        ],
    )
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[:4] == b"%PDF"
    recs = list(csv.DictReader(open(out.with_suffix(".csv"))))
    cells = {(x["condition"], x["label"]) for x in recs}
    for cond in ("in distribution", "20 m/s"):
        assert (cond, "rpf, no criterion") in cells
        assert (cond, "rpf, auto p99") in cells
    assert ("in distribution", "rpf, c_v<0.2") in cells  # the plan's own axis
    for x in recs:
        for o in ("collision", "timeout"):
            assert float(x[f"{o}_lo"]) <= float(x[f"{o}_pct"]) <= float(x[f"{o}_hi"])
        assert int(x["episodes"]) == 24
