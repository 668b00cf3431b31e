"""The coordinator in this process (workers = 0) on scripted eval jobs: the events it emits and
the summary it returns, failed and blocked jobs, retries, and a result that cannot be recorded
or whose lease was lost."""

from __future__ import annotations

import dataclasses

import pytest

from tram.config.experiments import parse_experiments
from tram.runner.coordinator import run_jobs
from tram.runner.plan import plan
from tram.store import open_store
from tram.store.db import LeaseLost

DOC = {
    "profiles": {"p": {"eval_episodes": 2, "eval_batch": 2}},
    "scenarios": {"s": {"env": "paperD", "params": {"n_cars": 1, "time_limit": 4.0}}},
    "agents": {"y": {"kind": "always_yield"}, "t": {"kind": "always_take_way"}},
    "experiments": {"e": {"agents": ["y", "t"], "scenarios": ["s"], "seeds": [0], "profile": "p"}},
}


def _setup(tmp_path, db_url):
    jobs = plan(parse_experiments(DOC, tmp_path / "x.toml"), "e")
    store = open_store(db_url)
    store.add_sweep("e", "p", "sha", "c", [j.row() for j in jobs])
    return store, jobs


def _run(store, jobs, **kw):
    seen = []
    summary = run_jobs(
        store,
        jobs,
        workers=0,
        eval_batch=2,
        events=lambda name, data: seen.append((name, data)),
        **kw,
    )
    return summary, seen


def test_events_and_summary_of_a_sweep_and_its_rerun(tmp_path, db_url, sql):
    store, jobs = _setup(tmp_path, db_url)
    summary, seen = _run(store, jobs)
    assert summary.ok and summary.ran == 2 and summary.already_done == 0
    names = [n for n, _ in seen]
    assert names[0] == "start" and seen[0][1] == {"total": 2, "done": 0, "todo": 2}
    done = [d for n, d in seen if n == "done"]
    assert {d["job"].key for d in done} == {j.key for j in jobs}
    assert all(d["result"]["summary"]["episodes"] == 2 for d in done)
    assert sql(db_url, "select count(*) from episodes") == [(4,)]
    again, seen = _run(store, jobs)
    assert again.ok and again.ran == 0 and again.already_done == 2
    assert seen == [("start", {"total": 2, "done": 2, "todo": 0})]


def test_a_result_that_cannot_be_recorded_fails_only_its_job(tmp_path, db_url, sql, monkeypatch):
    store, jobs = _setup(tmp_path, db_url)
    bad = jobs[0].key
    real = store.record_result

    def record(key, result, prov, owner=None):
        assert owner is not None and owner.count(":") == 2  # under this coordinator's lease
        if key == bad:
            raise ValueError("the database refuses this value")
        return real(key, result, prov, owner=owner)

    monkeypatch.setattr(store, "record_result", record)
    summary, _ = _run(store, jobs)
    assert summary.ran == 1 and [j.key for j, _ in summary.failed] == [bad]
    (error,) = sql(db_url, f"select error from runs where key = '{bad}'")[0]
    assert error.startswith("recording the result failed: ValueError: the database refuses")
    assert sql(db_url, "select status from runs order by key") and not summary.ok
    # failed jobs are skipped, each counted, unless retried
    monkeypatch.setattr(store, "record_result", real)
    summary, seen = _run(store, jobs)
    assert summary.skipped_failed == 1 and summary.ran == 0 and not summary.ok
    summary, _ = _run(store, jobs, retry_failed=True)
    assert summary.ok and summary.ran == 1


def test_a_lost_lease_is_reported_with_its_job(tmp_path, db_url, monkeypatch):
    store, jobs = _setup(tmp_path, db_url)

    def record(key, result, prov, owner=None):
        raise LeaseLost("run is no longer leased", "another sweep took it over")

    monkeypatch.setattr(store, "record_result", record)
    summary, seen = _run(store, jobs[:1])
    lost = [d for n, d in seen if n == "lease_lost"]
    assert [d["job"].key for d in lost] == [jobs[0].key]
    assert lost[0]["error"] == "run is no longer leased (another sweep took it over)"
    assert summary.ran == 0 and not summary.failed


def test_a_job_whose_dependency_failed_is_blocked(tmp_path, db_url, sql):
    store, jobs = _setup(tmp_path, db_url)
    dep = jobs[0]
    child = dataclasses.replace(jobs[1], deps=(("weights", dep.key),))
    store.record_failure(
        dep.key, "boom", {"code_version": "c", "code_dirty": False, "packages": {}, "host": "h"}
    )
    summary, seen = _run(store, [dep, child])
    assert [j.key for j in summary.blocked] == [child.key]
    assert ("blocked", {"job": child}) in seen
    assert summary.skipped_failed == 1 and summary.ran == 0


@pytest.mark.parametrize("workers", [0, 2])
def test_executor_size_follows_workers(workers):
    from tram.runner.coordinator import make_executor

    ex = make_executor(workers)
    try:
        assert ex.slots == max(1, workers)
    finally:
        ex.shutdown(kill=True)
