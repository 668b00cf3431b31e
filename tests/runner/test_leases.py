"""Job claims and leases: two coordinators on one database never run the same job; a NaN
or a failure while recording fails one job, never the sweep (issue 7, bugs 1 and 2)."""

import os
import subprocess
import sys
import time

import pytest
from cli_helpers import tram
from store_rows import PROV, RUN_ROW

from tests.conftest import sql_rows
from tram.store import LeaseLost, open_store

ROW = {"key": "k" * 64, **RUN_ROW}
RESULT = {
    "wall_time_s": 1.0,
    "episodes": {
        "seed": 0,
        "index": [0],
        "outcome": ["goal"],
        "return": [1.0],
        "steps": [3],
        "time": [9.0],
    },
}

TOML = """
[profiles.tiny]
eval_episodes = {episodes}
eval_batch = 50
train_env_steps = 300
train.dqn = {{ learning_starts = 64, eps_decay_steps = 200, eval_every = 150, eval_episodes = 4, eval_batch = 4 }}
[scenarios.s]
env = "paperD"
params = {{ n_cars = 2 }}
[scenarios.hopeless]
env = "paperD"
description = "one decision per episode: no episode can reach the goal or a safe stop"
params = {{ n_cars = 1, time_limit = 2.0 }}
[agents.yield]
kind = "always_yield"
[agents.go]
kind = "always_take_way"
[agents.gap]
kind = "time_gap"
[agents.learner]
kind = "dqn"
params = {{ observation = "oracle" }}
[experiments.e]
agents = ["yield", "go", "gap"]
scenarios = ["s"]
seeds = {seeds}
profile = "tiny"
[experiments.nan]
agents = ["learner"]
scenarios = ["hopeless"]
seeds = [0]
profile = "tiny"
"""


def write(tmp_path, episodes=8, seeds="[0, 1]"):
    p = tmp_path / "experiments.toml"
    p.write_text(TOML.format(episodes=episodes, seeds=seeds))
    return p


# --- the store's claim and lease rules --------------------------------------------------


def test_a_job_is_claimed_once(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "abc", [ROW])
    assert store.claim(ROW["key"], "h:1:a", "h")
    assert not store.claim(ROW["key"], "h:2:b", "h")  # already running under a lease
    assert not store.claim(ROW["key"], "h:2:b", "h", retry_failed=True)


def test_recording_under_a_lost_lease_writes_nothing(store_url, sql):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "abc", [ROW])
    assert store.claim(ROW["key"], "h:1:a", "h")
    with pytest.raises(LeaseLost):
        store.record_result(ROW["key"], RESULT, PROV, owner="h:2:b")
    assert sql(store_url, "select count(*) from episodes") == [(0,)]
    assert sql(store_url, "select status, lease_owner from runs") == [("running", "h:1:a")]
    store.record_result(ROW["key"], RESULT, PROV, owner="h:1:a")
    assert sql(store_url, "select status, lease_owner from runs") == [("done", None)]


def test_only_an_expired_lease_is_released(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "abc", [ROW])
    # Another host's coordinator: its pid means nothing here, only its lease's expiry counts.
    assert store.claim(ROW["key"], "elsewhere:1:a", "elsewhere", lease_timeout_s=1.0)
    assert store.release_stale(host="here") == 0
    time.sleep(0.7)
    assert store.heartbeat("elsewhere:1:a", lease_timeout_s=1.0) == 1  # a live owner keeps it
    time.sleep(0.7)
    assert store.release_stale(host="here") == 0  # 1.4 s after the claim, 0.7 s after the beat
    time.sleep(0.5)
    assert store.release_stale(host="here") == 1  # no heartbeat for > 1 s
    assert store.statuses([ROW["key"]]) == {ROW["key"]: "pending"}
    assert sql_rows(store_url, "select lease_owner, lease_expires_at from runs") == [(None, None)]


def test_a_lease_keeps_the_timeout_its_owner_gave_it(db_url):
    """Issue 21: a sweep started with `--lease-timeout 5` beside a healthy one with 120 s took
    over its running jobs. The lease's expiry is its owner's, whoever looks at it."""
    store = open_store(db_url)
    store.add_sweep("e", "p", "sha", "abc", [ROW])
    assert store.claim(ROW["key"], "elsewhere:1:a", "elsewhere", lease_timeout_s=120)
    time.sleep(1.2)
    # a coordinator whose own timeout is 1 s looks: the 120-s lease is 1.2 s old, still live
    assert store.release_stale(host="here") == 0
    assert not store.claim(ROW["key"], "here:2:b", "here", lease_timeout_s=1.0)
    (expiry,) = sql_rows(db_url, "select lease_expires_at from runs")[0]
    (beat,) = sql_rows(db_url, "select heartbeat_at from runs")[0]
    assert _seconds(expiry) - _seconds(beat) == pytest.approx(120, abs=1e-3)


def _seconds(stamp) -> float:
    from datetime import datetime

    return (stamp if isinstance(stamp, datetime) else datetime.fromisoformat(stamp)).timestamp()


def test_a_live_coordinator_on_this_host_keeps_its_lease(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "abc", [ROW])
    assert store.claim(ROW["key"], f"h:{os.getpid()}:a", "h", lease_timeout_s=3600)
    assert store.release_stale(host="h") == 0


# --- sweeps ------------------------------------------------------------------------------


def test_two_sweeps_at_once_run_every_job_exactly_once(tmp_path, sql):
    """Two `tram sweep` processes started together on one new database."""
    seeds = list(range(6))
    exp = write(tmp_path, episodes=600, seeds=str(seeds))
    db_url = f"sqlite:///{tmp_path / 'results' / 'tram.db'}"
    cmd = [
        sys.executable,
        "-m",
        "tram.cli",
        "sweep",
        "e",
        "-e",
        str(exp),
        "--db",
        db_url,
        "--workers",
        "1",
    ]
    procs = [
        subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    n_jobs = 3 * len(seeds)
    assert sql(db_url, "select status, count(*) from runs group by status") == [("done", n_jobs)]
    assert sql(db_url, "select max(attempts), min(attempts) from runs") == [(1, 1)]
    assert sql(db_url, "select count(*) from episodes")[0][0] == n_jobs * 600
    ran = [int(o.split(" ran")[0].rsplit(", ", 1)[1]) for o in outs]
    assert sum(ran) <= n_jobs and all(
        "done by another sweep" in o or r == n_jobs for o, r in zip(outs, ran)
    )


def test_a_nan_metric_is_stored_and_the_rerun_goes_on(tmp_path, sql, db_url):
    """No evaluation episode can succeed, so success_time is NaN (stored as NULL)."""
    exp = write(tmp_path)
    r = tram("sweep", "nan", "-e", exp, "--db", db_url, "--workers", "0")
    assert r.exit_code == 0, r.output
    assert sql(db_url, "select status, count(*) from runs group by status") == [("done", 2)]
    assert (
        sql(db_url, "select count(*) from metrics where name = 'success_time' and value is null")[
            0
        ][0]
        >= 1
    )
    assert (
        sql(db_url, "select count(*) from metrics where name = 'goal_rate' and value = 0")[0][0]
        >= 1
    )
    r = tram("sweep", "nan", "-e", exp, "--db", db_url, "--workers", "0")
    assert r.exit_code == 0 and "2 already done, 0 ran" in r.output


def test_a_failure_while_recording_fails_that_job_only(tmp_path, sql, store_url, monkeypatch):
    from tram.store.db import Store

    real = Store.record_result

    def refuse_gap(self, key, result, *a, **k):
        (agent,) = sql(store_url, f"select agent from runs where key = '{key}'")[0]
        if agent == "gap":
            raise ValueError("the database refused a value")
        return real(self, key, result, *a, **k)

    monkeypatch.setattr(Store, "record_result", refuse_gap)
    exp = write(tmp_path)
    r = tram("sweep", "e", "-e", exp, "--db", store_url, "--workers", "0")
    assert r.exit_code == 1
    assert dict(sql(store_url, "select status, count(*) from runs group by status")) == {
        "done": 4,
        "failed": 2,
    }
    errors = [e for (e,) in sql(store_url, "select error from runs where status = 'failed'")]
    assert all(
        "recording the result failed" in e and "Traceback" in e and "refused" in e for e in errors
    )
    assert sql(store_url, "select count(*) from episodes")[0][0] == 4 * 8
