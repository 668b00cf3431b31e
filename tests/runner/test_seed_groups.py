"""Seed groups: train jobs that differ only in seed run in one execution, each its own run."""

import dataclasses
import json
from pathlib import Path

import pytest

from tram.config.experiments import parse_experiments
from tram.contract import agents as registry
from tram.contract.agents import TrainOutput
from tram.runner.coordinator import run_jobs
from tram.runner.plan import plan
from tram.store import open_store

DOC = {
    "profiles": {
        "p": {"eval_episodes": 4, "eval_batch": 4, "train_env_steps": 10, "seed_group": 3}
    },
    "scenarios": {"s": {"env": "paperD", "params": {"n_cars": 1}}},
    "agents": {"t": {"kind": "grouped_toy"}},
    "experiments": {
        "e": {"agents": ["t"], "scenarios": ["s"], "seeds": [0, 1, 2, 3], "profile": "p"}
    },
}


@pytest.fixture
def calls(monkeypatch):
    """A trainable kind that can train a seed group; it records each execution's seeds."""
    seen: list = []
    flags: set = set()

    def one(params, train, *, seeds, checkpoint_paths, total_env_steps, **_):
        seen.append(list(seeds))
        if "boom" in flags:
            raise RuntimeError("group exploded")
        outs = []
        for seed, path in zip(seeds, checkpoint_paths, strict=True):
            Path(path).write_bytes(f"weights of seed {seed}".encode())
            outs.append(
                TrainOutput(
                    checkpoint=Path(path),
                    env_steps=total_env_steps,
                    metrics=[(total_env_steps, "seed", float(seed))],
                )
            )
        return outs[:-1] if "short" in flags else outs

    def single(params, train, *, seed, checkpoint_path, total_env_steps, **kw):
        return one(
            params,
            train,
            seeds=[seed],
            checkpoint_paths=[checkpoint_path],
            total_env_steps=total_env_steps,
        )[0]

    base = registry.AGENT_KINDS["always_yield"]
    kind = dataclasses.replace(
        base, name="grouped_toy", trainable=True, train=single, train_group=one, train_family="toy"
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "grouped_toy", kind)
    return seen, flags


def jobs_of(tmp_path):
    return plan(parse_experiments(DOC, tmp_path / "x.toml"), "e")


def test_a_group_trains_seeds_together_and_each_stays_its_own_run(tmp_path, db_url, sql, calls):
    seen, _ = calls
    jobs = jobs_of(tmp_path)
    store = open_store(db_url)
    store.add_sweep(
        "e", "p", "sha", "c", [j.row() for j in jobs], deps=[d for j in jobs for d in j.dep_rows()]
    )
    summary = run_jobs(store, jobs, workers=0, eval_batch=4, group_size=3)
    assert summary.ok and summary.ran == 8
    assert sorted(map(sorted, seen)) == [[0, 1, 2], [3]]  # group of 3, then the one left
    assert sql(db_url, "select count(*) from checkpoints") == [(4,)]
    # each run has its own checkpoint file and metrics
    for key, seed in sql(db_url, "select key, seed from runs where kind = 'train'"):
        assert store.checkpoint_file(key).read_bytes() == f"weights of seed {seed}".encode()
        assert sql(db_url, f"select value from metrics where run_key = '{key}'") == [(float(seed),)]
    # grouping is not part of any key: the same plan without groups is already done
    assert run_jobs(store, jobs, workers=0, eval_batch=4, group_size=1).already_done == 8


def test_a_failed_group_fails_each_member_with_the_traceback(tmp_path, db_url, sql, calls):
    _, flags = calls
    flags.add("boom")
    jobs = [j for j in jobs_of(tmp_path) if j.kind == "train"][:3]
    store = open_store(db_url)
    store.add_sweep("e", "p", "sha", "c", [j.row() for j in jobs])
    summary = run_jobs(store, jobs, workers=0, eval_batch=4, group_size=3)
    assert len(summary.failed) == 3
    errors = sql(db_url, "select error from runs where status = 'failed'")
    assert len(errors) == 3 and all("group exploded" in e and "Traceback" in e for (e,) in errors)


def test_an_interrupted_group_puts_every_member_back_to_pending(
    tmp_path, db_url, sql, calls, monkeypatch
):
    from tram.runner import jobs as job_exec

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(job_exec, "run_train_group", interrupted)
    jobs = [j for j in jobs_of(tmp_path) if j.kind == "train"][:3]
    store = open_store(db_url)
    store.add_sweep("e", "p", "sha", "c", [j.row() for j in jobs])
    summary = run_jobs(store, jobs, workers=0, eval_batch=4, group_size=3)
    assert summary.interrupted
    assert sql(db_url, "select status, count(*), max(lease_owner) from runs group by status") == [
        ("pending", 3, None)
    ]


def test_a_sweep_trains_dqn_seeds_in_one_group(tmp_path, db_url, sql):
    """The dqn kind trains a seed group; every seed is its own done run with a checkpoint."""
    from typer.testing import CliRunner

    from tram.cli import app

    exp = tmp_path / "experiments.toml"
    exp.write_text("""
[profiles.tiny]
eval_episodes = 4
eval_batch = 4
train_env_steps = 256
seed_group = 3
train.dqn = { learning_starts = 64, eps_decay_steps = 128, eval_every = 128, eval_episodes = 4, eval_batch = 4, num_envs = 8 }
[scenarios.s]
env = "paperD"
params = { n_cars = 1 }
[agents.d]
kind = "dqn"
params = { observation = "oracle" }
[experiments.e]
agents = ["d"]
scenarios = ["s"]
seeds = [0, 1, 2]
profile = "tiny"
""")
    r = CliRunner().invoke(app, ["sweep", "e", "-e", str(exp), "--db", db_url, "--workers", "0"])
    assert r.exit_code == 0, r.output
    assert sql(db_url, "select kind, status, count(*) from runs group by kind, status") == [
        ("eval", "done", 3),
        ("train", "done", 3),
    ]
    assert sql(db_url, "select count(distinct sha256) from checkpoints") == [(3,)]
    summaries = [
        json.loads(s) for (s,) in sql(db_url, "select summary from runs where kind = 'train'")
    ]
    assert [(s["seed_group"], s["env_steps"]) for s in summaries] == [(3, 256)] * 3


def test_run_train_group_into_an_existing_folder_and_one_result_per_key(tmp_path, calls):
    from tram.runner import jobs as job_exec

    _, flags = calls
    trains = [j for j in jobs_of(tmp_path) if j.kind == "train"][:2]
    root = tmp_path / "checkpoints"
    root.mkdir()  # the artifact root exists already (every sweep after the first)
    keys = [j.key for j in trains]
    out = job_exec.run_train_group([j.config for j in trains], keys, root)
    assert sorted(out) == sorted(keys)
    for j in trains:
        assert (root / f"{j.key}.pt").read_bytes() == f"weights of seed {j.config['seed']}".encode()
        assert out[j.key]["summary"]["seed_group"] == 2
    flags.add("short")  # a kind that returns fewer results than it was given seeds
    with pytest.raises(ValueError, match="zip"):
        job_exec.run_train_group([j.config for j in trains], keys, root)
