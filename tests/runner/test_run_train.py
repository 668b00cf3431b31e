"""jobs.run_train and run_eval in this process with scripted kinds: where the checkpoint goes,
what the kind is handed (progress callback, snapshot arguments only when it can resume, the env
kind and the overridden params an agent is built for), what the result records."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from tram.contract import agents as registry
from tram.contract import envs
from tram.contract.agents import TrainOutput
from tram.runner import jobs

CONFIG = {
    "job": "train",
    "agent": {"kind": "scripted_train", "params": {}, "train": {}},
    "env": {"kind": "paperD", "params": {}},
    "seed": 7,
    "total_env_steps": 30,
}


@pytest.fixture
def handed(monkeypatch):
    """Installs the kind (resumable or not); returns the kwargs each training was handed."""
    seen: list[dict] = []

    def train(params, train, *, seed, checkpoint_path, total_env_steps, **kw):
        seen.append({"seed": seed, **kw})
        if kw.get("on_progress") is not None:
            kw["on_progress"](total_env_steps, total_env_steps)
        if "snapshot_path" in kw:
            Path(kw["snapshot_path"]).write_bytes(b"state")  # left by a training that ends
        Path(checkpoint_path).write_bytes(b"weights")
        return TrainOutput(
            checkpoint=Path(checkpoint_path),
            metrics=[(total_env_steps, "m", 1.0)],
            wall_time_s=2.5,
            env_steps=total_env_steps,
            grad_steps=4,
            summary={"extra": 1},
        )

    def install(resumable: bool) -> list[dict]:
        kind = dataclasses.replace(
            registry.AGENT_KINDS["always_yield"],
            name="scripted_train",
            trainable=True,
            train=train,
            resumable=resumable,
        )
        monkeypatch.setitem(registry.AGENT_KINDS, "scripted_train", kind)
        return seen

    return install


def test_run_train_writes_the_checkpoint_under_a_new_nested_root_and_records_it(tmp_path, handed):
    seen = handed(False)
    root = tmp_path / "a" / "b"  # neither folder exists yet
    progress = []
    out = jobs.run_train(CONFIG, "k1", root, on_progress=lambda n, t: progress.append((n, t)))
    assert (root / "k1.pt").read_bytes() == b"weights" and not (root / "k1.pt.partial").exists()
    assert progress == [(30, 30)]  # the coordinator's callback reaches the kind
    assert seen[0]["seed"] == 7 and "snapshot_path" not in seen[0]
    assert out["wall_time_s"] == 2.5 and out["metrics"] == [(30, "m", 1.0)]
    assert out["summary"] == {
        "env_steps": 30,
        "grad_steps": 4,
        "train_time_s": 2.5,
        "metric_unit": "env_steps",  # TrainOutput's default
        "extra": 1,
    }
    assert [c["path"] for c in out["checkpoints"]] == ["k1.pt"]
    assert out["checkpoints"][0]["bytes"] == len(b"weights")


def test_only_a_resumable_kind_gets_snapshot_arguments(tmp_path, handed):
    seen = handed(False)
    jobs.run_train(CONFIG, "k1", tmp_path, snapshot_every=5)  # cannot resume: none
    assert "snapshot_path" not in seen[-1] and "snapshot_every" not in seen[-1]
    seen = handed(True)
    jobs.run_train(CONFIG, "k2", tmp_path, snapshot_every=0)  # 0: snapshots off
    assert "snapshot_path" not in seen[-1]
    jobs.run_train(CONFIG, "k3", tmp_path, snapshot_every=1)  # every env step
    assert seen[-1]["snapshot_path"] == tmp_path / "k3.resume.pt"
    assert seen[-1]["snapshot_every"] == 1
    assert not (tmp_path / "k3.resume.pt").exists()  # a finished job leaves no snapshot


def test_run_eval_builds_the_agent_for_the_env_kind_and_the_overridden_params(monkeypatch):
    base = registry.AGENT_KINDS["always_yield"]
    built = []

    def build(*args, **kw):
        built.append(kw)
        return base.build(*args, **kw)

    monkeypatch.setitem(
        registry.AGENT_KINDS,
        "yield_seen",
        dataclasses.replace(base, name="yield_seen", build=build),
    )
    paper_d = envs.env_kinds()["paperD"]
    params = paper_d.resolve({"n_cars": 1})
    config = {
        "job": "eval",
        "agent": {"kind": "yield_seen", "params": {}},
        "env": {"kind": "paperD", "params": params},
        "episode_seed": 5,
        "episodes": 2,
        "eval_overrides": {"ood_speed": 15.0},
    }
    out = jobs.run_eval(config, None, eval_batch=2)
    (kw,) = built
    assert kw["env"] is paper_d and kw["episode_seed"] == 5
    assert kw["env_params"] == paper_d.apply_overrides(params, {"ood_speed": 15.0})
    assert kw["env_params"] != params  # the override, not the scenario's own speeds
    assert out["summary"]["episodes"] == 2 and out["episodes"]["seed"] == 5
    summary = out["summary"]
    assert summary["env_steps_per_s"] == pytest.approx(summary["env_steps"] / out["wall_time_s"])
