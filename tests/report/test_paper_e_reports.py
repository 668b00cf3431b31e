"""Paper E's reports: the pure rules on synthetic frames, then every `tram report --paper E`
figure and table from a tiny sweep (2 tasks, 600 steps; Chain, CartPole and dm_LQR_2_1), their
numbers checked against the stored metrics and summaries."""

from __future__ import annotations

import csv
import io
import json
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from cli_helpers import sweep_once, tram

from tram.report.paper_e import data as D

PNG, PDF = b"\x89PNG", b"%PDF"

# --- pure functions --------------------------------------------------------------------------


def test_standard_error_is_sd_over_sqrt_n():
    v = [1.0, 2.0, 3.0, 4.0]
    assert D.standard_error(v) == pytest.approx(np.std(v, ddof=1) / 2.0)
    assert D.standard_error([1.0, 2.0, math.nan, 3.0, 4.0]) == D.standard_error(v)
    assert math.isnan(D.standard_error([5.0]))
    assert D.mean_se([2.0, 4.0]) == (3.0, pytest.approx(math.sqrt(2.0) / math.sqrt(2.0)), 2)
    assert D.mean_se([])[2] == 0
    frame = pd.DataFrame({"g": ["a", "a", "a", "b"], "x": [1.0, 2.0, 6.0, 7.0]})
    out = D.over_tasks(frame, ["g"], "x").set_index("g")
    assert out.loc["a", "mean"] == 3.0
    assert out.loc["a", "se"] == pytest.approx(np.std([1, 2, 6], ddof=1) / math.sqrt(3))
    assert out.loc["a", "n"] == 3 and out.loc["b", "n"] == 1 and math.isnan(out.loc["b", "se"])


def test_loglog_fit_recovers_a_power_law():
    x = np.array([1e-3, 1e-2, 0.1, 1.0, 10.0])
    slope, intercept = D.loglog_fit(x, 3.0 * x**1.7)
    assert slope == pytest.approx(1.7)
    assert intercept == pytest.approx(math.log10(3.0))
    assert all(math.isnan(v) for v in D.loglog_fit([0.5], [2.0]))  # one point: no line
    assert all(math.isnan(v) for v in D.loglog_fit([0.5, 0.5], [2.0, 3.0]))  # one x


def test_transfer_rules_on_synthetic_curves():
    steps = np.arange(100, 1001, 100)
    # a constant 2 per step: nothing to learn; every rate is 2
    q = D.transfer_quantities(steps, 2.0 * steps)
    assert q == {"jumpstart": 2.0, "asymptotic": 2.0, "learning_steps": 100.0}
    # 0 per step up to step 300, then 1 per step
    cum = np.maximum(steps - 300, 0).astype(float)
    q = D.transfer_quantities(steps, cum)
    assert q["jumpstart"] == 0.0  # C(100) / 100
    assert q["asymptotic"] == pytest.approx(1.0)  # (C(1000) - C(800)) / 200
    assert q["learning_steps"] == 400.0  # the interval (300, 400] reaches 0.95
    # a rate that rises linearly, 1 to 10 over the intervals: the asymptote is the mean of
    # the last two intervals' rates (9.5), 95 % of the way from 1 is 9.075, reached at 1000
    rates = np.arange(1.0, 11.0)
    q = D.transfer_quantities(steps, np.cumsum(rates * 100))
    assert q["jumpstart"] == 1.0
    assert q["asymptotic"] == pytest.approx(9.5)
    assert q["learning_steps"] == 1000.0
    # unsorted input and a logged origin give the same
    order = np.r_[0, np.arange(1, len(steps) + 1)[::-1]]
    s0, c0 = np.r_[0, steps][order], np.r_[0.0, np.cumsum(rates * 100)][order]
    assert D.transfer_quantities(s0, c0) == q
    # a falling rate: learning_steps is the first logged step
    assert D.transfer_quantities(steps, np.cumsum(rates[::-1]))["learning_steps"] == 100.0


def test_transfer_table_pairs_by_task():
    rows = []
    for agent, seeds, base in (("psrl", (0, 1, 2), 1.0), ("mlemtrl", (0, 1), 3.0)):
        for s in seeds:
            rows.append(
                {
                    "env": "Chain",
                    "setting": "realisable",
                    "agent": agent,
                    "seed": s,
                    "jumpstart": base + s,
                    "asymptotic": base * 2 + s * s,
                    "learning_steps": 100.0 * (s + 1) * (base == 1.0),
                    "final_regret": 10.0 * base + s,
                    "final_reward": 0.0,
                }
            )
    per_task = pd.DataFrame(rows)
    t = D.transfer_table(per_task, agents=("mlemtrl", "psrl")).set_index("agent")
    assert list(t.columns[2:]) == list(D.TABLE_1_COLUMNS[3:])
    m, p = t.loc["mlemtrl"], t.loc["psrl"]
    assert (m["tasks"], m["pairs"], p["tasks"], p["pairs"]) == (2, 2, 3, 0)
    assert m["regret"] == 30.5 and m["regret_se"] == pytest.approx(0.5)
    assert m["jumpstart_diff"] == 2.0 and m["jumpstart_diff_se"] == 0.0  # seed 2 unpaired
    assert m["asymptotic_diff"] == 4.0
    assert m["learning_steps_diff"] == -150.0  # mlemtrl 0 vs psrl 100, 200
    assert m["learning_steps_diff_se"] == pytest.approx(50.0)
    assert p["regret"] == 11.0 and math.isnan(p["jumpstart_diff"])


def _job(agent, scenario, seed, kind="mlemtrl", p=None):
    train = {} if p is None else {"prior_p": p}
    return SimpleNamespace(
        key=f"{agent}-{scenario}-{seed}",
        kind="train",
        agent=agent,
        agent_kind=kind,
        scenario=scenario,
        seed=seed,
        config={"agent": {"train": train}},
    )


def test_jobs_frames_and_diagnostics_on_synthetic_summaries():
    jobs = [
        _job("mlemtrl", "paperE-cartpole-realisable", 0),
        _job("mlemtrl", "paperE-cartpole-nonrealisable", 0),
        _job("mlemtrl", "paperE-cartpole-nonrealisable", 1),
        _job("meta-mlemtrl-p025", "paperE-chain-realisable", 0, "meta_mlemtrl", 0.25),
        _job("source-model", "paperE-chain-p001", 0, "model_fit"),
    ]
    found = D.learner_jobs(jobs)
    assert len(found) == 4  # the source fit is not on a target scenario
    assert set(D.learner_jobs(jobs, envs=["chain"])) == {jobs[3].key}
    assert [D.prior_p(jobs[0]), D.prior_p(jobs[3])] == [1.0, 0.25]
    cart = {j.key: j for j in jobs[:3]}
    summaries = {
        jobs[0].key: {"kl_best_proxy": 0.1, "cumulative_regret": 0.0},
        jobs[1].key: {"kl_best_proxy": 2.0, "cumulative_regret": 40.0},
        jobs[2].key: {"kl_best_proxy": 0.5, "cumulative_regret": 5.0},
    }
    f = D.regret_kl_frame(summaries, cart)
    assert list(f.columns) == ["seed", "setting", "kl", "regret", "measure", "shown"]
    assert list(f["setting"]) == ["realisable", "non-realisable", "non-realisable"]
    assert list(f["shown"]) == [False, True, True]  # zero regret is left out
    s = {
        jobs[1].key: {
            "target": {"realisability_gap": 0.2, "in_hull": False},
            "kl_best_proxy": 1.0,
            "estimation_error_l1": 0.5,
        },
        jobs[2].key: {"target": {"realisability_gap": 0.4, "in_hull": False}},
        jobs[3].key: {
            "target": {"realisability_gap": 0.0, "in_hull": True},
            "value_gap": 1.0,
            "e9_bound": 0.5,
        },
    }
    per_run = D.diagnostics_per_run(s, {k: j for k, j in found.items() if k in s})
    t = D.diagnostics_table(per_run, agents=("meta-mlemtrl-p025", "mlemtrl"))
    assert list(t["agent"]) == ["meta-mlemtrl-p025", "mlemtrl"]  # Chain before CartPole
    cp = t.set_index("agent").loc["mlemtrl"]
    assert cp["gap"] == pytest.approx(0.3) and cp["in_hull"] == 0.0 and cp["tasks"] == 2
    assert cp["kl_best_proxy"] == 1.0 and math.isnan(cp["kl_best_proxy_se"])
    assert pd.isna(cp["e9_held"]) and math.isnan(cp["value_gap"])
    ch = t.set_index("agent").loc["meta-mlemtrl-p025"]
    assert (ch["e9_held"], ch["e9_runs"], ch["in_hull"]) == (0, 1, 1.0)


# --- from a tiny sweep -----------------------------------------------------------------------

CHAIN_SOURCES = [0.01, 0.2, 0.5]
CART_SOURCES = [
    "{ length = 0.4, masspole = 0.1 }",
    "{ length = 0.6, masspole = 0.2 }",
    "{ length = 0.5, masscart = 1.5 }",
    "{ length = 0.8, masspole = 0.05, masscart = 0.8 }",
]
LQR_SEEDS = [100, 101, 102, 103]


def _toml() -> str:
    out = [
        """
[profiles.tiny]
train_env_steps = 600
train.model_fit = { env_steps = 400 }
train.mlemtrl = { log_every = 100, replan_every = 50 }
train.psrl = { log_every = 100, replan_every = 50 }
[agents.source-model]
kind = "model_fit"
[agents.mlemtrl]
kind = "mlemtrl"
paper_label = "MLEMTRL"
[agents.meta-mlemtrl]
kind = "meta_mlemtrl"
paper_label = "Meta-MLEMTRL"
train = { prior_p = 0.5 }
[agents.meta-mlemtrl-p0]
kind = "meta_mlemtrl"
train = { prior_p = 0.0 }
[agents.psrl]
kind = "psrl"
paper_label = "PSRL"
"""
    ]
    fam = {}
    for i, slip in enumerate(CHAIN_SOURCES):
        out.append(f'[scenarios.paperE-chain-s{i}]\nenv = "chain"\nparams = {{ slip = {slip} }}\n')
    fam["chain"] = (
        "chain",
        [f"{{ slip = {s} }}" for s in CHAIN_SOURCES],
        [f"paperE-chain-s{i}" for i in range(3)],
        "",
    )
    for i, src in enumerate(CART_SOURCES):
        out.append(f'[scenarios.paperE-cartpole-s{i}]\nenv = "cartpole"\nparams = {src}\n')
    fam["cartpole"] = (
        "cartpole",
        CART_SOURCES,
        [f"paperE-cartpole-s{i}" for i in range(4)],
        "min_gap = 0.01, ",
    )
    for s in LQR_SEEDS:
        out.append(f'[scenarios.paperE-lqr21-s{s}]\nenv = "lqr"\nparams = {{ task_seed = {s} }}\n')
    fam["lqr21"] = (
        "lqr",
        [f"{{ task_seed = {s} }}" for s in LQR_SEEDS],
        [f"paperE-lqr21-s{s}" for s in LQR_SEEDS],
        "min_gap = 0.005, ",
    )
    targets = []
    for name, (env, params, scenarios, extra) in fam.items():
        for setting, word in (("realisable", "realisable"), ("nonrealisable", "non_realisable")):
            sc = f"paperE-{name}-{setting}"
            targets.append(sc)
            src = ", ".join(f'{{ agent = "source-model", scenario = "{s}" }}' for s in scenarios)
            out.append(
                f'[scenarios.{sc}]\nenv = "{env}"\nparams = {{ target = {{ setting = "{word}", '
                f"{extra}sources = [{', '.join(params)}] }} }}\n"
                f"train_from = {{ sources = [{src}] }}\n"
            )
    out.append(
        f"""
[experiments.paperE]
agents = ["mlemtrl", "meta-mlemtrl", "psrl"]
scenarios = {json.dumps(targets)}
seeds = [0, 1]
profile = "tiny"
include = ["paperE-ablation"]
[experiments.paperE-ablation]
agents = ["meta-mlemtrl-p0", "meta-mlemtrl", "mlemtrl"]
scenarios = ["paperE-chain-realisable", "paperE-chain-nonrealisable"]
seeds = [0, 1]
profile = "tiny"
"""
    )
    return "\n".join(out)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paperE")
    exp, url, _ = sweep_once(tmp, _toml(), "paperE")
    return tmp, exp, url


@pytest.fixture(scope="module")
def stored(swept):
    """(agent, scenario, seed) -> summary of every finished learner run."""
    from tests.conftest import sql_rows

    _tmp, _exp, url = swept
    rows = sql_rows(
        url,
        "select agent, scenario, seed, summary from runs where status = 'done' and "
        "agent != 'source-model'",
    )
    return {(a, s, int(k)): json.loads(v) if isinstance(v, str) else v for a, s, k, v in rows}


def _report(swept, *args):
    _tmp, exp, url = swept
    r = tram("report", "--paper", "E", *args, "-e", exp, "--db", url, columns=250)
    assert r.exit_code == 0, r.output
    return r.output


def _figure(swept, number, name="fig.png", *args):
    tmp = swept[0]
    out = tmp / f"e{number}-{name}"
    text = _report(swept, "--figure", number, "-o", out, *args)
    assert f"wrote {out}" in text.replace("\n", "")
    return out, pd.read_csv(out.with_suffix(".csv"))


def _table(swept, number):
    out = swept[0] / f"table{number}.csv"  # the notes go to stderr, the rows to the file
    _report(swept, "--table", number, "-f", "csv", "-o", out)
    return list(csv.DictReader(io.StringIO(out.read_text())))


def _se(values):
    return float(np.std(values, ddof=1) / math.sqrt(len(values)))


def test_sweep_made_every_learner_run(stored):
    agents = {(a, s) for a, s, _ in stored}
    assert len(stored) == 2 * (3 * 6 + 2)  # 3 learners x 6 targets + p0 on 2, 2 tasks each
    assert ("meta-mlemtrl-p0", "paperE-chain-nonrealisable") in agents


def test_figure_2_is_the_mean_and_se_over_tasks(swept, stored):
    path, df = _figure(swept, "2")
    assert path.read_bytes()[:4] == PNG
    assert list(df.columns) == ["env", "setting", "agent", "step", "mean", "se", "n"]
    assert set(df["env"]) == {"Chain", "dm_LQR_2_1"}  # CartPole is Fig. 3's
    assert set(df["agent"]) == {"mlemtrl", "meta-mlemtrl", "psrl"}
    assert set(df["step"]) == {100, 200, 300, 400, 500, 600}
    last = df[df["step"] == 600]
    assert len(last) == 2 * 2 * 3
    for _, r in last.iterrows():
        env = {"Chain": "chain", "dm_LQR_2_1": "lqr21"}[r["env"]]
        setting = r["setting"].replace("-", "")
        finals = [
            stored[(r["agent"], f"paperE-{env}-{setting}", s)]["cumulative_reward"] for s in (0, 1)
        ]
        assert r["n"] == 2
        assert r["mean"] == pytest.approx(np.mean(finals))
        assert r["se"] == pytest.approx(_se(finals))


def test_figure_3_points_are_the_cartpole_summaries(swept, stored):
    path, df = _figure(swept, "3", "fig.pdf")
    assert path.read_bytes()[:4] == PDF
    assert list(df.columns) == ["seed", "setting", "kl", "regret", "measure", "shown"]
    assert len(df) == 4  # 2 settings x 2 tasks, MLEMTRL only
    # CartPole's regret in the planner's cost: its reward saturates at one per step
    assert (df["measure"] == "cumulative_cost_regret").all()
    for _, r in df.iterrows():
        setting = r["setting"].replace("-", "")
        s = stored[("mlemtrl", f"paperE-cartpole-{setting}", int(r["seed"]))]
        assert r["kl"] == pytest.approx(s["kl_best_proxy"])
        assert r["regret"] == pytest.approx(s["cumulative_cost_regret"])
        shown = s["cumulative_cost_regret"] > 0 and s["kl_best_proxy"] > 0
        assert bool(r["shown"]) == shown
    meta = _figure(swept, "3", "meta.png", "--agent", "meta-mlemtrl")[1]
    assert len(meta) == 4
    for _, r in meta.iterrows():
        setting = r["setting"].replace("-", "")
        s = stored[("meta-mlemtrl", f"paperE-cartpole-{setting}", int(r["seed"]))]
        assert r["kl"] == pytest.approx(s["kl_best_proxy"])


def test_figure_4_is_the_ablation_over_p(swept, stored):
    path, df = _figure(swept, "4")
    assert path.read_bytes()[:4] == PNG
    assert sorted(df["p"].unique()) == [0.0, 0.5, 1.0]
    agent_of = {0.0: "meta-mlemtrl-p0", 0.5: "meta-mlemtrl", 1.0: "mlemtrl"}
    last = df[df["step"] == 600]
    assert len(last) == 2 * 3
    for _, r in last.iterrows():
        assert r["agent"] == agent_of[r["p"]]
        setting = r["setting"].replace("-", "")
        finals = [
            stored[(r["agent"], f"paperE-chain-{setting}", s)]["cumulative_reward"] for s in (0, 1)
        ]
        assert r["mean"] == pytest.approx(np.mean(finals))
        assert r["se"] == pytest.approx(_se(finals))


def test_table_1_regret_and_rules_from_the_stored_curves(swept, stored):
    from tests.conftest import sql_rows

    rows = _table(swept, "1")
    assert len(rows) == 3 * 2 * 3  # envs x settings x learners
    assert list(rows[0])[1:] == list(D.TABLE_1_COLUMNS)
    envs = {"Chain": "chain", "dm_LQR_2_1": "lqr21", "CartPole": "cartpole"}
    agents = {"MLEMTRL": "mlemtrl", "Meta-MLEMTRL": "meta-mlemtrl", "PSRL": "psrl"}
    assert [r["env"] for r in rows[::6]] == ["Chain", "dm_LQR_2_1", "CartPole"]
    url = swept[2]
    curves = sql_rows(
        url,
        "select r.agent, r.scenario, r.seed, m.step, m.value from metrics m join runs r "
        "on r.key = m.run_key where m.name = 'cumulative_reward'",
    )
    per = {}
    for a, sc, seed, step, v in curves:
        per.setdefault((a, sc, int(seed)), []).append((int(step), float(v)))
    for r in rows:
        sc = f"paperE-{envs[r['env']]}-{r['setting'].replace('-', '')}"
        agent = agents[r["agent"]]
        regrets = [stored[(agent, sc, s)]["cumulative_regret"] for s in (0, 1)]
        assert int(r["tasks"]) == 2
        assert float(r["regret"]) == pytest.approx(np.mean(regrets))
        assert float(r["regret_se"]) == pytest.approx(_se(regrets))
        if agent == "psrl":
            assert int(r["pairs"]) == 0 and r["jumpstart_diff"] == ""
            continue
        assert int(r["pairs"]) == 2
        for q in D.QUANTITIES:
            diffs = []
            for s in (0, 1):
                mine = sorted(per[(agent, sc, s)])
                base = sorted(per[("psrl", sc, s)])
                qa = D.transfer_quantities([x for x, _ in mine], [y for _, y in mine])[q]
                qb = D.transfer_quantities([x for x, _ in base], [y for _, y in base])[q]
                diffs.append(qa - qb)
            assert float(r[f"{q}_diff"]) == pytest.approx(np.mean(diffs))
            assert float(r[f"{q}_diff_se"]) == pytest.approx(_se(diffs), abs=1e-12)


def test_table_2_diagnostics_from_the_summaries(swept, stored):
    rows = _table(swept, "2")
    assert len(rows) == 3 * 2 * 2  # envs x settings x transfer learners
    assert {r["agent"] for r in rows} == {"MLEMTRL", "Meta-MLEMTRL"}
    envs = {"Chain": "chain", "dm_LQR_2_1": "lqr21", "CartPole": "cartpole"}
    agents = {"MLEMTRL": "mlemtrl", "Meta-MLEMTRL": "meta-mlemtrl"}
    for r in rows:
        sc = f"paperE-{envs[r['env']]}-{r['setting'].replace('-', '')}"
        runs = [stored[(agents[r["agent"]], sc, s)] for s in (0, 1)]
        gaps = [s["target"]["realisability_gap"] for s in runs]
        assert float(r["gap"]) == pytest.approx(np.mean(gaps))
        assert float(r["gap_se"]) == pytest.approx(_se(gaps), abs=1e-15)
        kls = [s["kl_best_proxy"] for s in runs]
        assert float(r["kl_best_proxy"]) == pytest.approx(np.mean(kls))
        err = [s["estimation_error_l1"] for s in runs]
        assert float(r["estimation_error"]) == pytest.approx(np.mean(err))
        tv = [s["total_deviation_l1"] for s in runs]
        assert float(r["total_deviation"]) == pytest.approx(np.mean(tv))
        assert float(r["in_hull"]) == np.mean([s["target"]["in_hull"] for s in runs])
        if r["env"] == "Chain":
            held = sum(s["value_gap"] <= s["e9_bound"] for s in runs)
            assert (int(r["e9_held"]), int(r["e9_runs"])) == (held, 2)
            assert float(r["e9_bound"]) == pytest.approx(np.mean([s["e9_bound"] for s in runs]))
        else:
            assert r["e9_held"] == r["e9_runs"] == r["value_gap"] == ""


@pytest.mark.parametrize("fmt", ["terminal", "md", "latex"])
def test_tables_render_in_every_format(swept, fmt):
    for number in ("1", "2"):
        text = _report(swept, "--table", number, "-f", fmt)
        assert "no paper column" in text or "has no such table" in text
        assert "Meta-MLEMTRL" in text


def test_figures_without_runs_fail_in_one_line(swept, tmp_path):
    _tmp, exp, _url = swept
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    assert tram("db", "upgrade", "--db", empty).exit_code == 0
    r = tram("report", "--paper", "E", "--figure", "2", "-e", exp, "--db", empty)
    assert r.exit_code != 0 and "no finished" in r.output
    r = tram("report", "--paper", "E", "--figure", "3", "--agent", "psrl", "-e", exp, "--db", empty)
    assert r.exit_code != 0 and "PSRL uses no source models" in r.output
