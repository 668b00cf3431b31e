"""`tram eval`: evaluations at env overrides (--ood-speed), planned, stored, idempotent."""

import dataclasses
import gc
import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import tram

from tram.agents.paper_d.scripted import AlwaysYield
from tram.config.experiments import load_experiments
from tram.contract import agents as registry
from tram.contract import envs
from tram.errors import TramError
from tram.report.stats import wilson_interval
from tram.runner.evaluate_plan import EvalRequest, parse_values, plan_eval
from tram.runner.plan import plan

TOML = """
[profiles.tiny]
eval_episodes = 16
eval_batch = 16
train_env_steps = 600
train.dqn = { learning_starts = 128, eps_decay_steps = 400, eval_every = 300, eval_episodes = 8, eval_batch = 8, num_envs = 8 }
[scenarios.s]
env = "paperD"
params = { n_cars = 2 }
[agents.go]
kind = "always_take_way"
[agents.dqn]
kind = "dqn"
params = { observation = "observed" }
[experiments.paperD]
agents = ["go", "dqn"]
scenarios = ["s"]
seeds = [0, 1]
profile = "tiny"
[experiments.scripted]
agents = ["go"]
scenarios = ["s"]
seeds = [0]
profile = "tiny"
"""


def write(tmp_path, text=TOML):
    p = tmp_path / "experiments.toml"
    p.write_text(text)
    return p


# --- value parsing ------------------------------------------------------------------------


def test_parse_values_single_list_and_inclusive_ranges():
    assert parse_values("20") == (20.0,)
    assert parse_values("10:20:2") == (10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
    assert parse_values("10:19:2") == (10.0, 12.0, 14.0, 16.0, 18.0)  # 20 would pass the end
    assert parse_values("10:12") == (10.0, 11.0, 12.0)  # step 1 by default
    steps = parse_values("10:11:0.1")  # float steps: the end is still included, values clean
    assert len(steps) == 11 and steps[3] == 10.3 and steps[-1] == 11.0
    assert parse_values("10,15,10:12") == (10.0, 15.0, 11.0, 12.0)  # in order, each once


@pytest.mark.parametrize(
    "text", ["fast", "nan", "inf", "20:10", "10:20:0", "10:20:-1", "1:2:3:4", "0:1000:1", ""]
)
def test_parse_values_rejects_bad_input(text):
    with pytest.raises(TramError) as exc:
        parse_values(text, "--ood-speed")
    assert "--ood-speed" in exc.value.line()


def test_thresholds_may_be_inf_speeds_may_not():
    assert parse_values("0.2,inf", "--cv-safe", inf=True) == (0.2, float("inf"))
    with pytest.raises(TramError):
        parse_values("inf", "--ood-speed")
    with pytest.raises(TramError):
        parse_values("0:inf", "--cv-safe", inf=True)  # a range has finite ends


# --- planning -----------------------------------------------------------------------------


@pytest.fixture
def fake_threshold_kind(monkeypatch):
    """A scripted kind with a threshold axis, standing in for c_v_safe / zeta_threshold."""
    kind = dataclasses.replace(
        registry.AGENT_KINDS["always_yield"], name="fake_thr", thresholds=("zeta_threshold",)
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "fake_thr", kind)


def test_plan_adds_the_override_to_each_eval_of_the_experiment(tmp_path, fake_threshold_kind):
    text = TOML + '[agents.thr]\nkind = "fake_thr"\n'
    text = text.replace(
        'agents = ["go", "dqn"]',
        'agents = ["go", "dqn", "thr"]\nthresholds = { zeta_threshold = [0.5, 0.9] }',
    )
    file = load_experiments(write(tmp_path, text))
    sweep = plan(file, "paperD")
    ev = plan_eval(file, EvalRequest("paperD", overrides={"ood_speed": (10.0, 20.0)}))
    sweep_evals = [j for j in sweep if j.kind == "eval"]
    assert len(ev.jobs) == 2 * len(sweep_evals)  # (go, dqn, thr x 2) x 2 seeds x 2 speeds
    assert {json.dumps(j.config["eval_overrides"]) for j in ev.jobs} == {
        '{"ood_speed": 10.0}',
        '{"ood_speed": 20.0}',
    }
    assert not {j.key for j in ev.jobs} & {j.key for j in sweep}  # new keys: new results
    # The same trainings as the sweep's, and the jobs load exactly those checkpoints.
    assert set(ev.trainings) == {j.key for j in sweep if j.kind == "train"}
    assert {j.depends_on for j in ev.jobs if j.agent == "dqn"} == set(ev.trainings)
    # Stripped of the override, each job is one of the sweep's evaluations.
    stripped = {
        json.dumps({k: v for k, v in j.config.items() if k != "eval_overrides"}, sort_keys=True)
        for j in ev.jobs
    }
    assert stripped == {json.dumps(j.config, sort_keys=True) for j in sweep_evals}
    # Thresholds replace the experiment's axis; agents without the axis are evaluated once.
    ev = plan_eval(
        file,
        EvalRequest(
            "paperD",
            overrides={"ood_speed": (20.0,)},
            thresholds={"zeta_threshold": (0.7,)},
            episodes=3,
            agents=("thr", "go"),
        ),
    )
    assert sorted((j.agent, json.dumps(j.thresholds)) for j in ev.jobs) == [
        ("go", "{}"),
        ("go", "{}"),
        ("thr", '{"zeta_threshold": 0.7}'),
        ("thr", '{"zeta_threshold": 0.7}'),
    ]
    assert {j.config["episodes"] for j in ev.jobs} == {3} and ev.trainings == {}


def test_threshold_values_replace_the_axis_and_inf_is_stored(tmp_path, db_url, fake_threshold_kind):
    text = TOML + (
        '[agents.thr]\nkind = "fake_thr"\n[experiments.t]\nagents = ["thr", "go"]\n'
        'scenarios = ["s"]\nseeds = [0]\nprofile = "tiny"\n'
        "thresholds = { zeta_threshold = [0.5] }\n"
    )
    exp = write(tmp_path, text)
    assert tram("db", "upgrade", "--db", db_url).exit_code == 0
    args = (
        "eval",
        "--ood-speed",
        "20",
        "--threshold",
        "zeta_threshold=0.7,inf",
        "-x",
        "t",
        "-e",
        exp,
        "--db",
        db_url,
        "--workers",
        "0",
        "-f",
        "csv",
    )
    r = tram(*args)
    assert r.exit_code == 0, r.output
    assert "3 jobs: 0 already done, 3 ran" in r.stderr  # go once, thr at 0.7 and inf
    thr = sorted(line.split(",")[2] for line in r.stdout.splitlines()[1:])
    assert thr == ["", "zeta_threshold=0.7", "zeta_threshold=inf"]  # CSV: empty, not "—"
    again = tram(*args)
    assert "3 already done, 0 ran" in again.stderr and again.stdout == r.stdout


@pytest.mark.parametrize(
    "request_kw, message",
    [
        ({"agents": ("nobody",)}, "unknown agent 'nobody'"),
        ({"scenarios": ("elsewhere",)}, "unknown scenario 'elsewhere'"),
        ({"overrides": {"ood_speed": (25.0,)}}, "outside the accepted range [1, 20]"),
        ({"overrides": {"gravity": (9.8,)}}, "accepts no evaluation override 'gravity'"),
        ({"thresholds": {"c_v_safe": (0.2,)}}, "threshold axis 'c_v_safe' is accepted by none"),
        ({"episodes": 0}, "--episodes must be positive"),
    ],
)
def test_plan_refuses_bad_requests(tmp_path, request_kw, message):
    file = load_experiments(write(tmp_path))
    with pytest.raises(TramError) as exc:
        plan_eval(file, EvalRequest("paperD", **request_kw))
    assert message in exc.value.line()


# --- end to end (Paper D: a scripted agent and a tiny trained DQN) -------------------------


def _settled(path: Path) -> bool:
    wal = path.with_name(path.name + "-wal")
    return not wal.exists() or wal.stat().st_size == 0


def test_eval_end_to_end_idempotent_and_refusals_leave_the_database_intact(
    sql, tmp_path, db_url, monkeypatch
):
    exp = write(tmp_path)
    path = Path(db_url.removeprefix("sqlite:///"))
    common = ("-x", "paperD", "-e", exp, "--db", db_url, "--workers", "0")
    gc.disable()  # as in test_sweep: only tram may close the accepted commands' connections
    try:
        assert tram("sweep", "scripted", "-e", exp, "--db", db_url, "--workers", "0").exit_code == 0
        assert _settled(path)
        before = path.read_bytes()
        r = tram("eval", "--ood-speed", "20", *common)  # the DQN is not trained yet
        assert r.exit_code == 2
        assert "no trained agent 'dqn'" in r.output and "tram sweep paperD" in r.output
        gc.collect()
        assert _settled(path) and path.read_bytes() == before

        assert tram("sweep", "paperD", "-e", exp, "--db", db_url, "--workers", "0").exit_code == 0
        ran = {}  # env params of each evaluation, seen where the env is made
        kind = envs.ENV_KINDS["paperD"]

        def make_vec(params, n, seed, observation):
            ran.setdefault((params["v_desired_min"], params["v_desired_max"]), 0)
            ran[(params["v_desired_min"], params["v_desired_max"])] += 1
            return kind.make_vec(params, n, seed, observation)

        monkeypatch.setitem(envs.ENV_KINDS, "paperD", dataclasses.replace(kind, make_vec=make_vec))
        r = tram("eval", "--ood-speed", "1.5,20", *common)
        assert r.exit_code == 0, r.output
        assert "8 jobs: 0 already done, 8 ran" in r.stderr
        assert ran == {(1.5, 1.5): 4, (20.0, 20.0): 4}  # 2 agents x 2 seeds per speed
        first = r.stdout
        assert "ood" in first and "go" in first and "dqn" in first
        rows = sql(db_url, "select config from runs where kind = 'eval' and status = 'done'")
        overrides = [json.loads(c).get("eval_overrides") for (c,) in rows]
        assert sorted(map(json.dumps, overrides)).count('{"ood_speed": 20.0}') == 4
        # The override changes what happens: always-take-way at 1.5 m/s vs 20 m/s.
        outcomes = {}
        for speed in (1.5, 20.0):
            (key,) = [
                k
                for (k, c) in sql(
                    db_url,
                    "select key, config from runs where "
                    "agent = 'go' and seed = 0 and kind = 'eval'",
                )
                if json.loads(c).get("eval_overrides") == {"ood_speed": speed}
            ]
            outcomes[speed] = sql(
                db_url, f"select outcome from episodes where run_key = '{key}' order by \"index\""
            )
        assert len(outcomes[1.5]) == 16 and outcomes[1.5] != outcomes[20.0]

        # Second identical call: nothing recomputed, the same table.
        ended = sql(db_url, "select key, ended_at from runs order by key")
        ran.clear()
        r = tram("eval", "--ood-speed", "1.5,20", *common)
        assert r.exit_code == 0 and "8 already done, 0 ran" in r.stderr
        assert r.stdout == first and ran == {}
        assert sql(db_url, "select key, ended_at from runs order by key") == ended
        r = tram("eval", "--ood-speed", "20", *common, "-f", "csv")
        lines = r.stdout.splitlines()
        assert lines[0].startswith("scenario,agent,thresholds,ood_speed,seeds,episodes,goal_pct")
        assert len(lines) == 3  # go and dqn at 20 m/s
        assert _settled(path)

        # Bad input: one line, exit 2, the database file untouched.
        before = path.read_bytes()
        for args, message in [
            (("--ood-speed", "25"), "outside the accepted range [1, 20] m/s"),
            (("--ood-speed", "fast"), "'fast' is not a number"),
            (("--ood-speed", "20", "--agent", "nobody"), "unknown agent 'nobody'"),
            (("--ood-speed", "20", "--cv-safe", "0.2"), "'c_v_safe' is accepted by none"),
        ]:
            r = tram("eval", *args, *common)
            assert r.exit_code == 2, (args, r.output)
            assert message in r.output and len(r.output.strip().splitlines()) == 1
        monkeypatch.setitem(envs.ENV_KINDS, "paperD", dataclasses.replace(kind, eval_overrides={}))
        r = tram("eval", "--ood-speed", "20", *common)
        assert r.exit_code == 2 and "accepts no evaluation override 'ood_speed'" in r.output
        gc.collect()
        assert _settled(path) and path.read_bytes() == before
    finally:
        gc.enable()


# --- the per-episode value column ---------------------------------------------------------


class _QuarterFallback(AlwaysYield):
    """Reports `fallback_steps` = 2 for every fourth episode, 0 otherwise, and a continuous
    `spread` = index / 2 + 0.25."""

    def episode_values(self, done, info):
        idx = np.asarray(info["episode_index"])
        return {"fallback_steps": np.where(idx % 4 == 0, 2.0, 0.0), "spread": idx / 2 + 0.25}


def test_share_of_episodes_with_a_declared_value_above_zero(tmp_path, db_url, monkeypatch):
    base = registry.AGENT_KINDS["always_yield"]
    kind = dataclasses.replace(
        base,
        name="fake_fallback",
        episode_values=("fallback_steps", "spread"),
        build=lambda params, layout, *a, **k: _QuarterFallback(layout),
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "fake_fallback", kind)
    exp = write(
        tmp_path,
        TOML + '[agents.fb]\nkind = "fake_fallback"\n'
        '[experiments.fb]\nagents = ["fb"]\nscenarios = ["s"]\nseeds = [0, 1]\n'
        'profile = "tiny"\n',
    )
    common = ("-x", "fb", "-e", exp, "--db", db_url, "--workers", "0")
    assert tram("db", "upgrade", "--db", db_url).exit_code == 0
    r = tram("eval", "--ood-speed", "10", *common, "-f", "csv")
    assert r.exit_code == 0, r.output
    header, row = r.stdout.splitlines()
    rec = dict(zip(header.split(","), row.split(",")))
    lo, hi = wilson_interval(8, 32)  # episodes 0, 4, 8, 12 of each of 2 seeds
    assert float(rec["fallback_steps_positive_pct"]) == pytest.approx(25.0)
    assert float(rec["fallback_steps_positive_wilson_lo"]) == pytest.approx(100 * lo)
    assert float(rec["fallback_steps_positive_wilson_hi"]) == pytest.approx(100 * hi)
    assert float(rec["fallback_steps_mean"]) == pytest.approx(0.5)
    assert float(rec["spread_mean"]) == pytest.approx(np.arange(16).mean() / 2 + 0.25)
    # A count is shown as its share > 0, a continuous value as its mean.
    r = tram("eval", "--ood-speed", "10", *common, "-f", "md")
    header = r.stdout.splitlines()[2]
    assert "fallback_steps >0 %" in header and "spread mean" in header
    assert "spread >0 %" not in header
    r = tram("eval", "--ood-speed", "10", *common)  # 80 columns: the share, not the mean
    assert "fallback" in r.stdout and "25.00" in r.stdout
    assert "--wide adds the mean of spread" in " ".join(r.stdout.split())
    out = tmp_path / "table.txt"
    assert tram("eval", "--ood-speed", "10", *common, "--wide", "-o", out).exit_code == 0
    lines = out.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if "Agent" in line)
    assert lines[head].split()[-1] == "mean" and lines[head + 2].split()[-1] == "4"


# --- Paper C: the env kind's own fallback count and speed range ----------------------------


class _FallbackOnOdd:
    """Paper C: a_safe in odd-numbered episodes, take way in even ones."""

    name, observation = "fallback_on_odd", "observed"

    def __init__(self, fallback_action):
        self.fallback = fallback_action

    def reset(self, new_episode, obs, info):
        pass

    def act(self, obs, info):
        odd = np.asarray(info["next_episode_index"]) % 2 == 1
        return np.where(odd, self.fallback, 0).astype(np.int64)


PAPER_C = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
[scenarios.c]
env = "paperC"
[agents.odd]
kind = "fake_paper_c"
[experiments.paperC]
agents = ["odd"]
scenarios = ["c"]
seeds = [0]
profile = "tiny"
"""


def test_paper_c_fallback_share_and_speed_range(tmp_path, db_url, monkeypatch):
    from tram.sim.paper_c.params import PaperCParams

    fallback = PaperCParams().fallback_action
    kind = dataclasses.replace(
        registry.AGENT_KINDS["always_yield"],
        name="fake_paper_c",
        env_kinds=("paperC",),
        observation=lambda p: "observed",
        build=lambda *a, **k: _FallbackOnOdd(fallback),
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "fake_paper_c", kind)
    exp = write(tmp_path, PAPER_C)
    assert tram("db", "upgrade", "--db", db_url).exit_code == 0
    common = ("-e", exp, "--db", db_url, "--workers", "0")  # --experiment defaults to paperC
    r = tram("eval", "--ood-speed", "5", *common)
    assert r.exit_code == 2 and "outside the accepted range [10, 20] m/s" in r.output
    r = tram("eval", "--ood-speed", "10:20:10", *common, "-f", "csv")
    assert r.exit_code == 0, r.output
    header, *rows = r.stdout.splitlines()
    recs = [dict(zip(header.split(","), row.split(","))) for row in rows]
    assert [float(r["ood_speed"]) for r in recs] == [10.0, 20.0]
    for rec in recs:  # the env counts a_safe decisions: half the episodes use it
        assert float(rec["fallback_steps_positive_pct"]) == pytest.approx(50.0)
        assert float(rec["fallback_steps_mean"]) > 0
        assert sum(
            float(rec[f"{o}_pct"]) for o in ("goal", "collision", "timeout")
        ) == pytest.approx(100.0)


def test_plan_refusals_name_the_fix(tmp_path, monkeypatch):
    file = load_experiments(write(tmp_path))

    def refusal(**kw):
        with pytest.raises(TramError) as exc:
            plan_eval(file, EvalRequest("paperD", **kw))
        return exc.value.problem, exc.value.fix

    assert refusal(overrides={"ood_speed": (25.0,)})[1] == "pick values in [1, 20]"
    assert refusal(overrides={"gravity": (9.8,)})[1] == (
        "env kinds that do: none; its overrides: ood_speed"
    )
    # an override whose value is in range but whose resolved scenario the env kind refuses
    kind = envs.ENV_KINDS["paperD"]
    bad = envs.EvalOverride("no cars", 0.0, 1.0, apply=lambda p, v: {**p, "n_cars": -1})
    monkeypatch.setitem(
        envs.ENV_KINDS,
        "paperD",
        dataclasses.replace(kind, eval_overrides={**kind.eval_overrides, "nocars": bad}),
    )
    problem, fix = refusal(overrides={"nocars": (0.5,)})
    assert problem.startswith("scenario ") and " refuses nocars=0.5: " in problem
    assert fix == "pick other override values"


def test_threshold_words_are_checked_by_the_agent_kinds_hook(tmp_path, monkeypatch):
    seen = []

    def hook(thresholds, episodes):  # a kind that resolves the word "auto" only
        seen.append((dict(thresholds), episodes))
        if thresholds["zeta_threshold"] != "auto":
            raise ValueError("only auto")
        return {"zeta_threshold_auto": 1.0}

    kind = dataclasses.replace(
        registry.AGENT_KINDS["always_yield"],
        name="fake_thr",
        thresholds=("zeta_threshold",),
        plan_thresholds=hook,
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "fake_thr", kind)
    text = (TOML + '[agents.thr]\nkind = "fake_thr"\n').replace(
        'agents = ["go", "dqn"]',
        'agents = ["go", "dqn", "thr"]\nthresholds = { zeta_threshold = [0.5] }',
    )
    file = load_experiments(write(tmp_path, text))
    plan_eval(file, EvalRequest("paperD", thresholds={"zeta_threshold": ("auto",)}))
    assert ({"zeta_threshold": "auto"}, 1) in seen  # checked once, for one episode
    with pytest.raises(TramError) as exc:
        plan_eval(file, EvalRequest("paperD", thresholds={"zeta_threshold": ("bogus",)}))
    assert (exc.value.problem, exc.value.fix) == (
        "threshold zeta_threshold = 'bogus': only auto",
        "write auto or auto:P, or numbers",
    )
