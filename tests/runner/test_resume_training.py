"""A training killed mid-way (kill -9) resumes from its last snapshot (issue 7, item 10)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

TOML = """
[profiles.tiny]
eval_episodes = 4
eval_batch = 4
train_env_steps = {steps}
snapshot_every = {every}
train.dqn = {{ learning_starts = 64, eps_decay_steps = 2_000, eval_every = 2_000, eval_episodes = 4, eval_batch = 4, num_envs = 8, grad_steps_per_env_step = 0.25 }}
[scenarios.s]
env = "paperD"
params = {{ n_cars = 1 }}
[agents.d]
kind = "dqn"
params = {{ observation = "oracle" }}
[experiments.e]
agents = ["d"]
scenarios = ["s"]
seeds = [0]
profile = "tiny"
"""


def test_killed_training_resumes_from_its_last_snapshot(tmp_path, sql):
    steps, every = 8_000, 1_000
    exp = tmp_path / "experiments.toml"
    exp.write_text(TOML.format(steps=steps, every=every))
    db = tmp_path / "results" / "tram.db"
    url = f"sqlite:///{db}"
    cmd = [
        sys.executable,
        "-m",
        "tram.cli",
        "sweep",
        "e",
        "-e",
        str(exp),
        "--db",
        url,
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    root = tmp_path / "results" / "checkpoints"
    deadline = time.time() + 240
    snap = None
    while time.time() < deadline and proc.poll() is None:
        found = list(root.glob("*.resume.pt")) if root.exists() else []
        if found:
            try:
                if torch.load(found[0], weights_only=False)["env_steps"] >= 2 * every:
                    snap = found[0]
                    break
            except Exception:  # noqa: BLE001 - caught mid-replace: look again
                pass
        time.sleep(0.05)
    assert snap is not None and proc.poll() is None, "the training ended before it was killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(0.5)  # the worker dies with its parent (PDEATHSIG)
    saved = torch.load(snap, weights_only=False)["env_steps"]
    assert 2 * every <= saved < steps
    assert sql(url, "select status from runs where kind = 'train'") == [("running",)]

    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    ((summary, status),) = sql(url, "select summary, status from runs where kind = 'train'")
    summary = json.loads(summary)
    assert status == "done" and summary["env_steps"] == steps
    # It went on from the snapshot the kill left: at most one interval of work was repeated.
    assert summary["resumed_from"] == saved
    # One learning curve without repeats: every evaluation step once, up to the full budget.
    evals = [
        s for (s,) in sql(url, "select step from metrics where name = 'goal_rate' order by step")
    ]
    assert evals == list(range(2_000, steps + 1, 2_000))
    assert not list(root.glob("*.resume.pt")), "the snapshot outlived its finished training"


def test_a_snapshot_of_another_training_is_not_resumed(tmp_path):
    from tram.agents.dqn.config import DQNConfig
    from tram.agents.dqn.snapshot import Snapshot
    from tram.agents.dqn.train import train
    from tram.contract.envs import env_kinds

    kind = env_kinds()["paperD"]
    cfg = DQNConfig.from_dict(
        {
            "learning_starts": 32,
            "eval_every": 10_000,
            "eval_episodes": 2,
            "eval_batch": 2,
            "num_envs": 4,
        }
    )
    snap = Snapshot(Path(tmp_path / "s.resume.pt"), every=64)
    params = kind.resolve({"n_cars": 1})
    train(
        cfg,
        kind,
        params,
        seed=0,
        observation="oracle",
        total_env_steps=200,
        checkpoint_path=tmp_path / "a.pt",
        snapshot=snap,
    )
    assert snap.path.exists()  # left by a run that finished outside the runner
    other = train(
        cfg,
        kind,
        params,
        seed=1,
        observation="oracle",
        total_env_steps=200,
        checkpoint_path=tmp_path / "b.pt",
        snapshot=snap,
    )
    assert other.resumed_from == 0  # another seed: its snapshot does not match
    same = train(
        cfg,
        kind,
        params,
        seed=1,
        observation="oracle",
        total_env_steps=200,
        checkpoint_path=tmp_path / "c.pt",
        snapshot=snap,
    )
    assert same.resumed_from == 192 and same.env_steps == 200
