"""The worker's entry point `execute` with scripted job functions (progress units, result and
error shapes), the heartbeat thread's kind, and what the coordinator counts and estimates."""

from __future__ import annotations

import dataclasses
import os

from test_coordinator_events import _run, _setup

from tram.runner import coordinator
from tram.runner import jobs as job_exec

PROV = {"code_version": "c", "code_dirty": False, "packages": {}, "host": "h"}


def _execute(job):
    reports = []
    out = coordinator.execute(job, lambda name, n: reports.append((name, n)))
    return out, reports


def test_execute_reports_progress_in_each_jobs_unit_and_wraps_its_result(monkeypatch):
    calls = []

    def run_eval(config, checkpoint, eval_batch, on_progress=None):
        calls.append((config, checkpoint, eval_batch))
        on_progress(3)
        on_progress(1)
        return {"r": "eval"}

    def run_train(config, key, root, on_progress=None, snapshot_every=0, attempt=None):
        calls.append((config, key, root, snapshot_every, attempt))
        on_progress(10, 30)
        on_progress(30, 30)
        return {"r": "train"}

    def run_train_group(configs, keys, root, on_progress=None, snapshot_every=0, attempt=None):
        calls.append((configs, keys, root, snapshot_every, attempt))
        on_progress(8, 16)
        return {k: {"r": k} for k in keys}

    monkeypatch.setattr(job_exec, "run_eval", run_eval)
    monkeypatch.setattr(job_exec, "run_train", run_train)
    monkeypatch.setattr(job_exec, "run_train_group", run_train_group)

    ev = {"kind": "eval", "config": {"c": 1}, "checkpoint": "w.pt", "eval_batch": 4}
    assert _execute(ev) == (
        {"ok": True, "result": {"r": "eval"}},
        [("episodes", 3), ("episodes", 1)],
    )
    assert calls[-1] == ({"c": 1}, "w.pt", 4)

    tr = {
        "kind": "train",
        "config": {"c": 2},
        "key": "k",
        "artifact_root": "/a",
        "snapshot_every": 5,
        "attempt": "n0nce",
    }
    # env steps arrive as totals so far; the report carries the increments
    assert _execute(tr) == (
        {"ok": True, "result": {"r": "train"}},
        [("env_steps", 10), ("env_steps", 20)],
    )
    assert calls[-1] == ({"c": 2}, "k", "/a", 5, "n0nce")  # the attempt names its own file

    members = [{"config": {"s": 0}, "key": "a"}, {"config": {"s": 1}, "key": "b"}]
    group = {"kind": "train_group", "members": members, "artifact_root": "/a"}
    out, reports = _execute(group)
    assert out == {"ok": True, "results": {"a": {"r": "a"}, "b": {"r": "b"}}}
    assert reports == [("env_steps", 8)] and calls[-1] == (
        [{"s": 0}, {"s": 1}],
        ["a", "b"],
        "/a",
        0,
        None,
    )


def test_execute_returns_the_error_with_its_traceback(monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("group exploded")

    monkeypatch.setattr(job_exec, "run_eval", boom)
    out, reports = _execute({"kind": "eval", "config": {}, "eval_batch": 1})
    assert out["ok"] is False and reports == []
    assert out["error"].startswith(
        "RuntimeError: group exploded\nTraceback (most recent call last)"
    )


def test_the_heartbeat_is_a_daemon_thread(tmp_path, db_url):
    store, _ = _setup(tmp_path, db_url)
    hb = coordinator._Heartbeat(store, "h:1:a", 1.0)
    assert hb.daemon and hb.name == "tram-heartbeat"  # never keeps a dying sweep alive
    store.close()


def test_every_failed_job_is_counted_as_skipped(tmp_path, db_url):
    store, jobs = _setup(tmp_path, db_url)
    for j in jobs:
        store.record_failure(j.key, "boom", PROV)
    summary, seen = _run(store, jobs)
    assert summary.skipped_failed == len(jobs) == 2 and not summary.ok
    assert seen == [("start", {"total": 2, "done": 0, "todo": 0})]


def test_a_sweep_with_nothing_running_still_estimates_before_it_stops(tmp_path, db_url):
    store, jobs = _setup(tmp_path, db_url)
    waits = dataclasses.replace(jobs[0], deps=(("weights", "x" * 64),))  # never done here
    summary, seen = _run(store, [waits])
    assert [j.key for j in summary.blocked] == [waits.key]
    (estimate,) = [d for n, d in seen if n == "estimate"]
    assert estimate["seconds"] >= 0


def test_a_job_whose_dependency_failed_is_counted_blocked_once(tmp_path, db_url):
    store, jobs = _setup(tmp_path, db_url)
    dep, job = jobs
    store.record_failure(dep.key, "boom", PROV)
    waits = dataclasses.replace(job, deps=(("weights", dep.key),))
    summary, seen = _run(store, [waits])
    assert [j.key for j in summary.blocked] == [waits.key]
    assert [n for n, _ in seen].count("blocked") == 1


def test_a_job_another_coordinator_finishes_is_counted_done_elsewhere(tmp_path, store_url):
    store, jobs = _setup(tmp_path, store_url)
    mine, theirs = jobs
    assert store.claim(theirs.key, "other:1:x", "other")  # running under another live lease
    result = {"wall_time_s": 1.0, "summary": {}, "episodes": None}

    def events(name, data):
        seen.append((name, data))
        if name == "done" and data["job"].key == mine.key:  # meanwhile, the other one ends
            store.record_result(theirs.key, result, PROV, owner="other:1:x")

    seen = []
    summary = coordinator.run_jobs(store, jobs, workers=0, eval_batch=2, events=events)
    assert summary.ran == 1 and summary.done_elsewhere == 1 and summary.ok
    assert ("done_elsewhere", {"job": theirs}) in seen


def test_single_thread_sets_every_thread_count_to_one(monkeypatch):
    import torch

    names = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")
    for var in names:
        monkeypatch.setenv(var, "4")  # restored after the test
    old = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        job_exec.single_thread()
        assert [os.environ[v] for v in names] == ["1"] * 4
        assert torch.get_num_threads() == 1  # torch is loaded here: set at once
    finally:
        torch.set_num_threads(old)
