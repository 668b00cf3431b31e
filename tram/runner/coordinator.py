"""Run a planned sweep on worker processes; the coordinator is the database's only writer.

Workers receive a job's resolved config, compute, and return a plain dict. The coordinator
commits each job's results and its `done` status in one transaction. A killed sweep leaves
at most some runs marked `running` by a dead coordinator; the next sweep releases them, so
nothing finished is lost or recomputed and no job stays `running`.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import queue
import signal
import socket
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from tram.runner import jobs as job_exec
from tram.runner.plan import Job
from tram.runner.provenance import provenance
from tram.store.db import Store

_progress_queue: Any = None


@dataclass
class SweepSummary:
    total: int = 0
    already_done: int = 0
    ran: int = 0
    failed: list[tuple[Job, str]] = field(default_factory=list)
    blocked: list[Job] = field(default_factory=list)
    skipped_failed: int = 0
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        return not (self.failed or self.blocked or self.skipped_failed or self.interrupted)


def _die_with_parent() -> None:
    """Linux: a worker gets SIGKILL when the coordinator dies, even by kill -9."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:  # pragma: no cover - not Linux
        pass


def _init_worker(progress_queue) -> None:
    global _progress_queue
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the coordinator's to handle
    job_exec.single_thread()
    _progress_queue = progress_queue
    # Load every job's code now, not at a worker's first job: the runs then execute the code
    # the coordinator recorded as their code version, even if the tree changes mid-sweep.
    import tram.agents.belief_agents  # noqa: F401
    import tram.agents.dqn.train  # noqa: F401
    import tram.agents.scripted  # noqa: F401
    job_exec.single_thread()  # torch is loaded now: one thread


def _report_episodes(n: int) -> None:
    if _progress_queue is not None:
        _progress_queue.put(("episodes", n))


def execute(job: dict[str, Any]) -> dict[str, Any]:
    """Entry point in the worker: returns {'ok': True, 'result': ...} or the traceback."""
    try:
        if job["kind"] == "train":
            last = [0]

            def progress(done: int, total: int) -> None:
                if _progress_queue is not None:
                    _progress_queue.put(("env_steps", done - last[0]))
                last[0] = done

            result = job_exec.run_train(job["config"], job["key"], Path(job["checkpoint_dir"]),
                                        on_progress=progress)
        else:
            result = job_exec.run_eval(job["config"], job.get("checkpoint"), job["eval_batch"],
                                       on_progress=_report_episodes)
        return {"ok": True, "result": result}
    except Exception as exc:  # noqa: BLE001 - every failure is recorded, the sweep goes on
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"}


class _InlineExecutor:
    """workers=0: run jobs in this process (debugging, profiling)."""

    def submit(self, fn, *args):
        fut: Future = Future()
        fut.set_result(fn(*args))
        return fut

    def shutdown(self, **_):
        pass


def run_jobs(store: Store, jobs: list[Job], *, workers: int, eval_batch: int,
             checkpoint_dir: Path, retry_failed: bool = False,
             events: Callable[[str, dict], None] | None = None) -> SweepSummary:
    """Run every job of `jobs` that is not done; `events(name, data)` feeds the progress UI."""
    emit = events or (lambda name, data: None)
    host, pid = socket.gethostname(), os.getpid()
    prov = provenance()
    store.release_stale(host)
    status = store.statuses(j.key for j in jobs)
    summary = SweepSummary(total=len(jobs))
    todo: list[Job] = []
    for j in jobs:
        st = status.get(j.key, "pending")
        if st == "done":
            summary.already_done += 1
        elif st == "failed" and not retry_failed:
            summary.skipped_failed += 1
        else:
            todo.append(j)
    emit("start", {"total": len(jobs), "done": summary.already_done, "todo": len(todo)})
    if not todo:
        return summary

    ctx = mp.get_context("spawn")  # fresh interpreters: no forked torch or SQLite state
    progress_queue = ctx.Queue() if workers > 0 else None
    if workers > 0:
        executor = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                       initializer=_init_worker, initargs=(progress_queue,))
    else:
        executor = _InlineExecutor()
        job_exec.single_thread()
    running: dict[Future, Job] = {}
    pending = list(todo)
    try:
        while pending or running:
            status = store.statuses(j.depends_on for j in pending if j.depends_on)
            still: list[Job] = []
            for j in pending:
                dep = status.get(j.depends_on, "pending") if j.depends_on else "done"
                if dep == "failed":
                    summary.blocked.append(j)
                    emit("blocked", {"job": j})
                elif dep == "done" and len(running) < max(workers, 1):
                    payload = {"key": j.key, "kind": j.kind, "config": j.config,
                               "eval_batch": eval_batch, "checkpoint_dir": str(checkpoint_dir)}
                    if j.depends_on:
                        ck = store.checkpoint_of(j.depends_on)
                        payload["checkpoint"] = ck.path if ck else None
                    store.mark_running(j.key, host, pid)
                    running[executor.submit(execute, payload)] = j
                    emit("submitted", {"job": j, "running": len(running)})
                else:
                    still.append(j)
            pending = still
            if not running:
                # Nothing in flight and nothing submittable: what is left waits on
                # dependencies that will not finish in this sweep.
                summary.blocked.extend(pending)
                break
            finished, _ = wait(list(running), timeout=0.25, return_when=FIRST_COMPLETED)
            _drain(progress_queue, emit)
            broken = False
            for fut in finished:
                j = running.pop(fut)
                try:
                    out = fut.result()
                except BrokenProcessPool as exc:  # a worker died (killed, out of memory)
                    out = {"ok": False, "error": f"worker process died: {exc!r}"}
                    broken = True
                if out["ok"]:
                    store.record_result(j.key, out["result"], prov)
                    summary.ran += 1
                    emit("done", {"job": j, "result": out["result"], "running": len(running)})
                else:
                    store.record_failure(j.key, out["error"], prov)
                    summary.failed.append((j, out["error"]))
                    emit("failed", {"job": j, "error": out["error"], "running": len(running)})
            if broken:
                # The pool is unusable: jobs still in it go back to pending, a new pool goes on.
                store.mark_pending(j.key for j in running.values())
                pending = list(running.values()) + pending
                running.clear()
                executor.shutdown(wait=False, cancel_futures=True)
                executor = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                               initializer=_init_worker,
                                               initargs=(progress_queue,))
    except KeyboardInterrupt:
        summary.interrupted = True
        emit("interrupted", {})
    finally:
        if summary.interrupted or running:
            for p in getattr(executor, "_processes", {}).values():
                p.kill()
        executor.shutdown(wait=not summary.interrupted, cancel_futures=True)
        store.mark_pending(j.key for j in running.values())
    return summary


def _drain(q, emit) -> None:
    if q is None:
        return
    while True:
        try:
            name, n = q.get_nowait()
        except queue.Empty:
            return
        emit(name, {"n": n})
