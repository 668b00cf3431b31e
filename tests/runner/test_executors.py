"""The executors in this process: progress then one Finished per job, a worker that dies fails
exactly its job, slots are enforced, cancel and shutdown leave no worker behind."""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import time

import pytest

from tram.runner import executors
from tram.runner.executors import Finished, InProcessExecutor, LocalProcessExecutor, Progress


def _job(payload, report):
    """A worker's job: report progress n times, then return (or die, for payload "die")."""
    if payload.get("die"):
        os._exit(3)
    if payload.get("sleep"):
        time.sleep(payload["sleep"])
    for i in range(payload["n"]):
        report("episodes", i + 1)
    return {"ok": True, "result": payload["n"] * 10}


def _drain(ex, tokens, timeout=60.0):
    events, done, t0 = [], set(), time.monotonic()
    while done != set(tokens):
        assert time.monotonic() - t0 < timeout, events
        for ev in ex.poll(0.5):
            events.append(ev)
            if isinstance(ev, Finished):
                done.add(ev.token)
    return events


def test_in_process_executor_runs_one_job_per_poll():
    ex = InProcessExecutor(_job)
    assert ex.slots == 1 and ex.poll(0.0) == []
    ex.submit("a", {"n": 2})
    ex.submit("b", {"n": 1})
    ex.submit("c", {"n": 1})
    ex.cancel("c")
    assert ex.poll(0.0) == [
        Progress("a", "episodes", 1),
        Progress("a", "episodes", 2),
        Finished("a", {"ok": True, "result": 20}),
    ]
    assert ex.poll(0.0)[-1] == Finished("b", {"ok": True, "result": 10})
    assert ex.poll(0.0) == []  # c was cancelled
    ex.submit("d", {"n": 1})
    ex.shutdown()
    assert ex.poll(0.0) == []


def test_local_pool_reports_progress_and_results_per_job():
    ex = LocalProcessExecutor(2, _job)
    try:
        assert ex.slots == 2 and ex.poll(0.1) == []
        ex.submit("a", {"n": 3})
        ex.submit("b", {"n": 1})
        with pytest.raises(RuntimeError, match="^no free worker: submit at most `slots` jobs"):
            ex.submit("c", {"n": 1})
        events = _drain(ex, {"a", "b"})
        by = {t: [e for e in events if e.token == t] for t in "ab"}
        assert by["a"] == [Progress("a", "episodes", i) for i in (1, 2, 3)] + [
            Finished("a", {"ok": True, "result": 30})
        ]
        assert by["b"] == [Progress("b", "episodes", 1), Finished("b", {"ok": True, "result": 10})]
        assert len(ex.workers) == 2 and all(w.token is None for w in ex.workers)
        ex.submit("c", {"n": 0})  # an idle worker is reused, none is spawned
        assert len(ex.workers) == 2
        assert _drain(ex, {"c"}) == [Finished("c", {"ok": True, "result": 0})]
        procs = [w.process for w in ex.workers]
    finally:
        ex.shutdown()  # idle workers are asked to stop, and joined
    assert ex.workers == [] and not any(p.is_alive() for p in procs)


def test_a_dying_worker_fails_its_job_and_is_replaced():
    ex = LocalProcessExecutor(2, _job)
    try:
        ex.submit("ok", {"n": 1, "sleep": 0.5})
        ex.submit("dead", {"die": True})
        events = _drain(ex, {"ok", "dead"})
        (dead,) = [e for e in events if isinstance(e, Finished) and e.token == "dead"]
        assert dead.outcome == {
            "ok": False,
            "error": "worker process died (exit code 3) while running this job",
        }
        assert Finished("ok", {"ok": True, "result": 10}) in events
        assert len(ex.workers) == 1  # the dead one is gone
        ex.submit("again", {"n": 1})
        ex.submit("more", {"n": 1})  # a fresh worker takes the free slot
        assert len(ex.workers) == 2
        _drain(ex, {"again", "more"})
    finally:
        ex.shutdown(kill=True)


def test_cancel_kills_the_jobs_worker():
    ex = LocalProcessExecutor(1, _job)
    try:
        ex.submit("long", {"n": 1, "sleep": 30})
        (w,) = ex.workers
        ex.cancel("long")
        assert ex.workers == [] and not w.process.is_alive()
        ex.submit("next", {"n": 1})
        assert _drain(ex, {"next"})[-1] == Finished("next", {"ok": True, "result": 10})
    finally:
        ex.shutdown(kill=True)


def test_worker_main_in_this_process_sends_progress_then_the_outcome_per_job():
    """The worker loop runs in child processes, out of sight of coverage tools: run it here, on
    one end of a pipe whose other end has the jobs queued, then restore what it set up (the
    parent-death signal and the ignored Ctrl-C) for this test process."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    old_sig = ctypes.c_int(0)
    assert libc.prctl(2, ctypes.byref(old_sig)) == 0  # PR_GET_PDEATHSIG
    old_int = signal.getsignal(signal.SIGINT)
    parent, child = multiprocessing.Pipe()
    inits = []
    parent.send({"n": 2})
    parent.send({"n": 0})
    parent.send(None)  # stop
    try:
        executors._worker_main(child, _job, lambda: inits.append(1))
        now = ctypes.c_int(0)
        assert libc.prctl(2, ctypes.byref(now)) == 0
        assert now.value == signal.SIGKILL  # dies with the coordinator
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        libc.prctl(1, old_sig.value)  # PR_SET_PDEATHSIG
        signal.signal(signal.SIGINT, old_int)
    assert inits == [1]  # init ran once, before the first job
    got = []
    while parent.poll():
        got.append(parent.recv())
    assert got == [
        ("progress", "episodes", 1),
        ("progress", "episodes", 2),
        ("finished", {"ok": True, "result": 20}),
        ("finished", {"ok": True, "result": 0}),
    ]
    parent.close()
    child.close()


def test_worker_main_without_init_returns_on_none():
    parent, child = multiprocessing.Pipe()
    old_int = signal.getsignal(signal.SIGINT)
    parent.send(None)
    try:
        executors._worker_main(child, _job, None)
    finally:
        signal.signal(signal.SIGINT, old_int)
    assert not parent.poll()  # nothing sent back
    parent.close()
    child.close()
