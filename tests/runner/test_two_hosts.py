"""Coordinators on two hosts share one PostgreSQL database (issue 22): two processes whose host
names differ ($TRAM_HOSTNAME, read by tram.runner.provenance.host_name) run one sweep at
once, and every job runs exactly once; a coordinator on host B never takes over at once a live
lease of host A because A's pid does not exist on B: only the lease's expiry frees it there.

Each execution appends "host key" to a log file, so executions are counted where they happen,
not from what the database says."""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import Counter
from pathlib import Path

import pytest
from cli_helpers import SCRIPTED_TOML

#: A pid that exists nowhere: above Linux's largest pid_max (2**22).
DEAD_PID = 2**22 + 12345


def _plan(folder: Path, seeds: int):
    from tram.config import load_experiments
    from tram.runner.plan import plan

    exp = folder / "experiments.toml"
    exp.write_text(SCRIPTED_TOML.format(eval_batch=4, episodes=4, seeds=list(range(seeds))))
    return plan(load_experiments(exp), "e")


def _logging_executor(log: Path, seconds: float):
    """An in-process executor whose job appends "host key" to `log`, sleeps, and returns an
    empty result: an execution leaves one line, whichever coordinator ran it."""
    from tram.runner.executors import InProcessExecutor
    from tram.runner.provenance import host_name

    def job(payload, report):
        with open(log, "a") as fh:  # one short O_APPEND write per execution
            fh.write(f"{host_name()} {payload['key']}\n")
        time.sleep(seconds)
        return {"ok": True, "result": {"wall_time_s": seconds, "summary": {}}}

    return InProcessExecutor(job)


def _executions(log: Path) -> list[tuple[str, str]]:
    return [tuple(line.split()) for line in log.read_text().splitlines()]


def coordinate_as(host, url, folder, seeds, log, barrier, results) -> None:
    """One host's coordinator (a spawned process): add the sweep, then run it when both are
    ready."""
    try:
        os.environ["TRAM_HOSTNAME"] = host
        from tram.runner.coordinator import run_jobs
        from tram.store import open_store

        jobs = _plan(Path(folder), seeds)
        store = open_store(url)
        store.add_sweep("e", "tiny", "sha", "abc", [j.row() for j in jobs])
        barrier.wait(timeout=120)
        summary = run_jobs(
            store, jobs, workers=0, eval_batch=4, executor=_logging_executor(Path(log), 0.02)
        )
        store.close()
        results.put((host, summary.ran, summary.done_elsewhere, summary.ok))
    except BaseException as exc:  # reported to the test, which names it
        barrier.abort()
        results.put((host, f"{type(exc).__name__}: {str(exc)[:400]}", None, False))


def test_coordinators_on_two_hosts_run_one_sweep_and_each_job_once(tmp_path, pg_url, sql):
    seeds = 20
    n_jobs = 3 * seeds
    log = tmp_path / "executions.log"
    log.touch()
    ctx = multiprocessing.get_context("spawn")
    barrier, results = ctx.Barrier(2), ctx.Queue()
    hosts = ["host-a", "host-b"]
    env = os.environ.get("TRAM_ARTIFACTS")
    os.environ["TRAM_ARTIFACTS"] = str(tmp_path / "artifacts")  # the children inherit it
    try:
        procs = [
            ctx.Process(
                target=coordinate_as,
                args=(h, pg_url, str(tmp_path / h), seeds, str(log), barrier, results),
            )
            for h in hosts
        ]
        for h, p in zip(hosts, procs):
            (tmp_path / h).mkdir()
            p.start()
        outcomes = sorted(results.get(timeout=240) for _ in procs)
        for p in procs:
            p.join(timeout=60)
    finally:
        if env is None:
            os.environ.pop("TRAM_ARTIFACTS", None)
        else:
            os.environ["TRAM_ARTIFACTS"] = env
    assert [o[3] for o in outcomes] == [True, True], outcomes
    ran = {h: n for h, n, _, _ in outcomes}
    assert sum(ran.values()) == n_jobs
    assert all(n >= 1 for n in ran.values()), f"one host ran everything: {ran}"
    executions = _executions(log)
    per_key = Counter(k for _, k in executions)
    assert len(per_key) == n_jobs and set(per_key.values()) == {1}, per_key.most_common(3)
    assert Counter(h for h, _ in executions) == Counter(ran)
    assert sql(
        pg_url, "select status, min(attempts), max(attempts), count(*) from runs group by status"
    ) == [("done", 1, 1, n_jobs)]
    # each run names the host that ran it, and its lease is gone
    recorded = dict(sql(pg_url, "select key, host from runs where lease_owner is null"))
    assert recorded == {k: h for h, k in executions}


def _one_job_leased_by_a_dead_pid_on(host: str, url: str, folder: Path, lease_s: float):
    from tram.store import open_store

    (job,) = [j for j in _plan(folder, 1) if j.agent == "yield"]
    store = open_store(url)
    store.add_sweep("e", "tiny", "sha", "abc", [job.row()])
    assert store.claim(job.key, f"{host}:{DEAD_PID}:a", host, lease_timeout_s=lease_s)
    return store, job, time.monotonic()


@pytest.mark.parametrize("here", ["host-b", "host-a"])
def test_a_live_lease_of_another_host_waits_for_its_expiry_whatever_its_pid(
    tmp_path, pg_url, sql, monkeypatch, here
):
    """Host A's coordinator holds a job under a 3-s lease; its pid does not exist here. Run
    as host B, this coordinator must wait for the lease to expire (the pid means nothing on
    another machine); run as host A, the pid is this host's, gone: released at once."""
    from tram.runner.coordinator import run_jobs

    monkeypatch.setenv("TRAM_ARTIFACTS", str(tmp_path / "artifacts"))
    monkeypatch.setenv("TRAM_HOSTNAME", here)
    lease_s = 3.0
    store, job, claimed_at = _one_job_leased_by_a_dead_pid_on("host-a", pg_url, tmp_path, lease_s)
    log = tmp_path / "executions.log"
    log.touch()
    summary = run_jobs(
        store,
        [job],
        workers=0,
        eval_batch=4,
        lease_timeout_s=1.0,  # this coordinator's own leases: short, and it looks every 0.5 s
        executor=_logging_executor(log, 0.0),
    )
    waited = time.monotonic() - claimed_at
    store.close()
    assert summary.ran == 1 and summary.ok
    assert _executions(log) == [(here, job.key)]
    if here == "host-b":
        assert waited >= lease_s, f"host B took over a live lease of host A after {waited:.2f} s"
    else:
        assert waited < lease_s, f"host A waited {waited:.2f} s for a lease of its own dead pid"
    assert sql(pg_url, "select status, attempts, host from runs") == [("done", 2, here)]
