"""Run a planned sweep on an executor; the coordinator is the database's only writer.

Workers receive a job's resolved config, compute, and return a plain dict. The coordinator
claims each job atomically under its lease before submitting it, refreshes its leases by
heartbeats from a background thread, and commits each job's results and its `done` status in
one transaction. Several coordinators may run on one database at once: each job runs exactly
once, and a coordinator waits for jobs another one is running. A killed sweep leaves its jobs
`running` under a lease that stops being refreshed; the next sweep releases them once the lease
has timed out (at once when the dead coordinator was on this host), so nothing finished is lost
or recomputed and no job stays `running`.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import math
import os
import signal
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from tram.errors import TramError
from tram.runner import jobs as job_exec
from tram.runner.executors import Executor, Finished, InProcessExecutor, LocalProcessExecutor
from tram.runner.plan import Job
from tram.runner.provenance import host_name, provenance, run_provenance
from tram.runner.schedule import cost_model, priorities, remaining_seconds
from tram.store.db import DEFAULT_LEASE_TIMEOUT_S, LeaseLost, Store


@dataclass
class SweepSummary:
    total: int = 0
    already_done: int = 0
    ran: int = 0
    failed: list[tuple[Job, str]] = field(default_factory=list)
    blocked: list[Job] = field(default_factory=list)
    skipped_failed: int = 0
    #: Jobs another coordinator finished while this one waited for them.
    done_elsewhere: int = 0
    interrupted: bool = False
    #: What interrupted the sweep: "SIGINT" (Ctrl-C) or "SIGTERM" (a scheduler, docker stop).
    signal: str | None = None

    @property
    def ok(self) -> bool:
        return not (self.failed or self.blocked or self.skipped_failed or self.interrupted)


def init_worker(preload: tuple[str, ...] = ()) -> None:
    """A worker process: one thread, and the modules of the sweep's kinds loaded at start.

    Loading now, not at a worker's first job, makes the runs execute the code the coordinator
    recorded as their code version, even if the tree changes mid-sweep. Only what the jobs'
    kinds declare (`AgentKind.preload`) and the plug-ins' env and agent modules are loaded: a
    numpy-only paper's workers never import torch.
    """
    job_exec.single_thread()
    from tram.contract.agents import agent_kinds
    from tram.contract.envs import env_kinds

    agent_kinds(), env_kinds()
    for module in preload:
        importlib.import_module(module)
    job_exec.single_thread()  # torch may be loaded now: one thread


def preload_modules(jobs: list[Job]) -> tuple[str, ...]:
    """What a worker of these jobs imports at start: their agent kinds' `preload`."""
    from tram.contract.agents import agent_kinds

    kinds = agent_kinds()
    return tuple(
        dict.fromkeys(m for j in jobs if j.agent_kind in kinds for m in kinds[j.agent_kind].preload)
    )


def execute(job: dict[str, Any], report: Callable[[str, int], None]) -> dict[str, Any]:
    """Entry point in the worker: returns {'ok': True, 'result': ...} or the traceback."""
    try:
        last = [0]

        def progress(done: int, total: int) -> None:
            report("env_steps", done - last[0])
            last[0] = done

        job_exec.verify_checkpoints(job.get("checkpoints", {}), job.get("checkpoint_sha256", {}))
        sources, source_sha = job.get("sources") or {}, job.get("source_sha256") or {}
        job_exec.verify_checkpoints(
            {f"{r}[{i}]": p for r, ps in sources.items() for i, p in enumerate(ps)},
            {f"{r}[{i}]": h for r, hs in source_sha.items() for i, h in enumerate(hs) if h},
        )
        if job["kind"] == "train_group":
            results = job_exec.run_train_group(
                [m["config"] for m in job["members"]],
                [m["key"] for m in job["members"]],
                job["artifact_root"],
                on_progress=progress,
                snapshot_every=job.get("snapshot_every", 0),
                attempt=job.get("attempt"),
            )
            return {"ok": True, "results": results}
        if job["kind"] == "train":
            result = job_exec.run_train(
                job["config"],
                job["key"],
                job["artifact_root"],
                on_progress=progress,
                snapshot_every=job.get("snapshot_every", 0),
                attempt=job.get("attempt"),
                **({"sources": sources} if sources else {}),  # train_from only
            )
        else:
            result = job_exec.run_eval(
                job["config"],
                job.get("checkpoint"),
                job["eval_batch"],
                on_progress=lambda n: report("episodes", n),
            )
        return {"ok": True, "result": result}
    except TramError as exc:  # a fault with a known cause and fix: its one line says it all
        return {"ok": False, "error": exc.line()}
    except Exception as exc:  # noqa: BLE001 - every failure is recorded, the sweep goes on
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"}


def lease_owner_id() -> str:
    """host:pid:nonce; the nonce tells apart two coordinators that reuse a pid."""
    return f"{host_name()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class Terminated(KeyboardInterrupt):
    """SIGTERM (a cluster scheduler, `docker stop`, systemd): handled as Ctrl-C is."""


def _raise_terminated(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one must not cut the clean-up
    raise Terminated()


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While a sweep runs, SIGTERM stops it as Ctrl-C does: no more submissions, workers
    ended, leases released, a non-zero exit. Only the main thread may set handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@dataclass(frozen=True)
class _Lease:
    """Who claims jobs, and for how long each heartbeat extends their leases."""

    owner: str
    host: str
    timeout_s: float


class _Heartbeat(threading.Thread):
    """Refreshes this coordinator's leases while jobs compute (also in-process ones)."""

    def __init__(self, store: Store, owner: str, lease_timeout_s: float):
        super().__init__(daemon=True, name="tram-heartbeat")
        self.store, self.owner, self.lease_timeout_s = store, owner, lease_timeout_s
        self.interval_s = max(lease_timeout_s / 4, 0.05)  # three beats may be missed
        self.stopped = threading.Event()

    def run(self) -> None:
        while not self.stopped.wait(self.interval_s):
            try:
                self.store.heartbeat(self.owner, self.lease_timeout_s)
            except Exception:  # noqa: BLE001 - a busy database: the next beat retries
                continue

    def stop(self) -> None:
        self.stopped.set()


def make_executor(
    workers: int,
    preload: tuple[str, ...] = (),
    *,
    kind: str = "local",
    address: str | None = None,
) -> Executor:
    """`kind` "local": `workers` processes on this machine (0: this process); "ray": tasks on
    the Ray cluster at `address`, at most `workers` at once where it is > 0."""
    init = functools.partial(init_worker, preload)
    if kind == "ray":
        from tram.runner.ray_executor import RayExecutor

        return RayExecutor(execute, init, address=address, max_slots=workers or None)
    if workers > 0:
        return LocalProcessExecutor(workers, execute, init=init)
    job_exec.single_thread()
    return InProcessExecutor(execute)


def run_jobs(
    store: Store,
    jobs: list[Job],
    *,
    workers: int,
    eval_batch: int,
    retry_failed: bool = False,
    lease_timeout_s: float = DEFAULT_LEASE_TIMEOUT_S,
    group_size: int = 1,
    snapshot_every: int = 0,
    events: Callable[[str, dict], None] | None = None,
    executor: Executor | None = None,
    executor_kind: str = "local",
    address: str | None = None,
) -> SweepSummary:
    """Run every job of `jobs` that is not done; `events(name, data)` feeds the progress UI.

    With `group_size` > 1, train jobs that differ only in seed run up to that many in one
    execution where their agent kind can train a group; each stays its own run. Resumable
    kinds save their training state every `snapshot_every` env steps (0: never). The jobs
    compute on `executor`, else on `make_executor(workers, ..., kind=executor_kind, address)`.
    """
    emit = events or (lambda name, data: None)
    owner, host = lease_owner_id(), host_name()
    prov = provenance()
    store.release_stale(host=host)
    status = store.statuses(j.key for j in jobs)
    summary = SweepSummary(total=len(jobs))
    pending: list[Job] = []
    for j in jobs:
        st = status.get(j.key, "pending")
        if st == "done":
            summary.already_done += 1
        elif st == "failed" and not retry_failed:
            summary.skipped_failed += 1
        else:
            pending.append(j)
    emit("start", {"total": len(jobs), "done": summary.already_done, "todo": len(pending)})
    if not pending:
        return summary
    # Longest first, so no core idles at the end while one long training runs alone.
    model = _KnownCosts(cost_model(store), pending)
    rank = priorities(pending, model)
    pending.sort(key=lambda j: -rank[j.key])

    executor = executor or make_executor(
        workers, preload_modules(pending), kind=executor_kind, address=address
    )
    settings = {  # to every payload
        "eval_batch": eval_batch,
        "snapshot_every": snapshot_every,
        # this coordinator's attempts write checkpoints under names of their own
        "attempt": owner.rsplit(":", 1)[-1],
    }
    lease = _Lease(owner, host, lease_timeout_s)
    heartbeat = _Heartbeat(store, owner, lease_timeout_s)
    heartbeat.start()
    running: dict[str, list[Job]] = {}  # executor token -> the runs it computes
    known = _Statuses(store)
    started: dict[str, float] = {}
    last_release = last_estimate = time.monotonic()
    estimate_s = 0.0  # how long the last estimate took
    with _sigterm_as_interrupt():
        try:
            while pending or running:
                pending, waiting = _submit_ready(
                    store,
                    executor,
                    pending,
                    running,
                    summary,
                    lease,
                    retry_failed,
                    settings,
                    group_size,
                    emit,
                    known,
                )
                t = time.monotonic()
                started = {k: started.get(k, t) for k in running}
                # every second, or less often where it takes long: at most 5 % of the time
                if t - last_estimate > max(1.0, 20 * estimate_s) or not started:
                    emit(
                        "estimate",
                        {
                            "seconds": remaining_seconds(
                                pending,
                                [(j, started[k]) for k, js in running.items() for j in js],
                                model,
                                executor.slots,
                                t,
                            )
                        },
                    )
                    last_estimate = time.monotonic()
                    estimate_s = last_estimate - t
                if not running and not waiting:
                    # Nothing in flight here or elsewhere and nothing submittable: what is left
                    # waits on dependencies that will not finish in this sweep.
                    summary.blocked.extend(pending)
                    break
                if not running:
                    time.sleep(0.25)  # jobs run elsewhere: wait for them
                if time.monotonic() - last_release > min(lease_timeout_s / 2, 30.0):
                    store.release_stale(host=host)  # take over jobs of a dead coordinator
                    last_release = time.monotonic()
                finished: list[tuple[Job, dict]] = []
                for ev in executor.poll(timeout=0.25):
                    if not isinstance(ev, Finished):
                        emit(ev.name, {"n": ev.n})
                        continue
                    finished += _member_outcomes(running.pop(ev.token), ev.outcome)
                recorded = _record_all(store, finished, prov, owner, summary, emit, len(running))
                known.update(recorded)
        except KeyboardInterrupt as exc:
            summary.interrupted = True
            summary.signal = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
            emit("interrupted", {"signal": summary.signal})
        finally:
            heartbeat.stop()
            executor.shutdown(kill=summary.interrupted or bool(running))
            # Unfinished runs (a whole group's, when a group is interrupted) go back to pending.
            store.release([j.key for js in running.values() for j in js], owner)
    return summary


def _member_outcomes(members: list[Job], outcome: dict) -> list[tuple[Job, dict]]:
    """A group's outcome split into each run's: its own result, or the group's error."""
    if "results" not in outcome:
        return [(j, outcome) for j in members]
    return [(j, {"ok": True, "result": outcome["results"][j.key]}) for j in members]


class _KnownCosts:
    """The cost model's estimate of each job, computed once (the estimate runs every second
    over every pending job)."""

    def __init__(self, model, jobs: list[Job]):
        self.model = model
        self.cost = {j.key: model.seconds(j) for j in jobs}

    def seconds(self, job: Job) -> float:
        cost = self.cost.get(job.key)
        return self.model.seconds(job) if cost is None else cost


class _Statuses:
    """The runs' statuses as this coordinator knows them: its own claims and results at once,
    other coordinators' from the database: all pending runs' when it has nothing to submit
    (at most every 0.25 s) and before it concludes that nothing is left to wait for; every
    2 s those of the jobs its next rounds look at (less often where a read takes long: at
    most a tenth of the time goes to reading). A stale status costs at most a claim that
    changes no row: the claim decides."""

    def __init__(self, store: Store):
        self.store = store
        self.known: dict[str, str] = {}
        self.read_at = -math.inf
        self.read_s = 0.0
        self.starved = False
        self.scanned = 0  # how far into the pending jobs the last round looked

    def get(self, key: str) -> str:
        return self.known.get(key, "pending")

    def update(self, statuses: dict[str, str]) -> None:
        self.known.update(statuses)

    def due(self) -> bool:
        age = time.monotonic() - self.read_at
        return age >= max(2.0, 10 * self.read_s) or (self.starved and age >= 0.25)

    def read(self, pending: list[Job]) -> None:
        t0 = time.monotonic()
        keys = {j.key for j in pending} | {d for j in pending for _, d in j.deps}
        self.known.update(self.store.statuses(keys))
        self.read_at = time.monotonic()
        self.read_s = self.read_at - t0


def _submit_ready(
    store,
    executor,
    pending,
    running,
    summary,
    lease: _Lease,
    retry_failed,
    settings,
    group_size,
    emit,
    known: _Statuses,
) -> tuple[list[Job], int]:
    """Claim and submit jobs whose dependencies are done, in order, while slots are free; train
    jobs of one seed group go together, up to `group_size`. One call's claims are one
    transaction (`Store.claim_many`).

    Returns the jobs still pending and how many of them another coordinator is running.
    """
    whole = False  # whether every pending job's status was read now
    if known.due():  # starved: every job may matter; else the ones the next rounds look at
        whole = known.starved
        known.read(pending if whole else pending[: known.scanned + 2 * executor.slots + 256])
    scan = (len(running), executor.slots, summary, retry_failed, group_size, emit, known)
    still, waiting, scanned, groups = _scan(pending, *scan)
    if not groups and not running and not waiting and not whole:
        # about to wait or to stop: decide on what the database says now
        pending = still + pending[scanned:]  # those found done or blocked are counted
        known.read(pending)
        still, waiting, scanned, groups = _scan(pending, *scan)
    keys = [m.key for g in groups for m in g]
    claimed = store.claim_many(keys, lease.owner, lease.host, retry_failed, lease.timeout_s)
    # read once per call, not per payload: the artifact root, the dependencies' checkpoints
    root = store.artifact_root if claimed else None
    cks = store.checkpoints_of(d for g in groups for m in g if m.key in claimed for _, d in m.deps)
    for members in groups:
        mine = [m for m in members if m.key in claimed]
        lost = [m for m in members if m.key not in claimed]
        known.update({m.key: "running" for m in members})  # lost: another holds it (or did)
        waiting += len(lost)  # taken by another coordinator just now
        still.extend(lost)
        if mine:
            executor.submit(mine[0].key, _payload(store, mine, settings, root, cks))
            running[mine[0].key] = mine
            for m in mine:
                emit("submitted", {"job": m, "running": len(running)})
    rest = pending[scanned:]
    known.starved = len(running) < executor.slots and bool(still or rest)
    known.scanned = len(still)
    return still + rest, waiting


def _scan(pending, n_running, slots, summary, retry_failed, group_size, emit, known: _Statuses):
    """Walk `pending` in order until the free slots are spoken for. Returns the jobs kept, how
    many of them another coordinator runs, how many jobs were looked at, and the groups of
    jobs to claim."""
    claimable = ("pending", "failed") if retry_failed else ("pending",)

    def ready(j: Job) -> bool:
        return known.get(j.key) in claimable and all(known.get(d) == "done" for _, d in j.deps)

    still: list[Job] = []
    waiting = 0
    taken: set[str] = set()
    groups: list[list[Job]] = []
    scanned = 0
    for j in pending:
        if len(groups) >= slots - n_running:
            break
        scanned += 1
        if j.key in taken:
            continue
        st = known.get(j.key)
        if st == "done":  # finished by another coordinator
            summary.done_elsewhere += 1
            emit("done_elsewhere", {"job": j})
            continue
        dep_status = [known.get(d) for _, d in j.deps]
        if "failed" in dep_status:
            summary.blocked.append(j)
            emit("blocked", {"job": j})
            continue
        if st == "running" or "running" in dep_status:  # another coordinator holds it
            waiting += 1
            still.append(j)
            continue
        if not ready(j):
            still.append(j)
            continue
        members = [j] + (
            _group_mates(j, pending, taken, ready, group_size) if group_size > 1 else []
        )
        taken.update(m.key for m in members)
        groups.append(members)
    return still, waiting, scanned, groups


def _group_mates(j: Job, pending: list[Job], taken: set[str], ready, size: int) -> list[Job]:
    """Other ready train jobs of j's seed group, when its kind trains groups."""
    from tram.contract.agents import agent_kinds

    kind = agent_kinds().get(j.agent_kind)
    if j.kind != "train" or j.group is None or kind is None or kind.train_group is None:
        return []
    mates = [
        m
        for m in pending
        if m.group == j.group and m.key != j.key and m.key not in taken and ready(m)
    ]
    return mates[: size - 1]


def _payload(
    store: Store, members: list[Job], settings: dict[str, Any], root=None, checkpoints=None
) -> dict[str, Any]:
    """What a worker gets. The caller may have read the artifact root (`root`) and the
    dependencies' latest checkpoints (`checkpoints`, key -> Checkpoint) already."""
    root = store.artifact_root if root is None else root
    checkpoint_of = store.checkpoint_of if checkpoints is None else checkpoints.get
    if len(members) > 1:
        return {
            "kind": "train_group",
            "artifact_root": str(root),
            "members": [{"key": m.key, "config": m.config} for m in members],
            **settings,
        }
    (j,) = members
    if j.kind == "train" and j.deps:  # train_from: role -> the sources' checkpoints, in order
        sources: dict[str, list] = {}
        for role, dep in j.deps:
            sources.setdefault(role, []).append(checkpoint_of(dep))
        return {
            "key": j.key,
            "kind": j.kind,
            "config": j.config,
            **settings,
            "artifact_root": str(root),
            "sources": {
                r: [str(root / ck.path) if ck else None for ck in cks] for r, cks in sources.items()
            },
            "source_sha256": {
                r: [ck.sha256 if ck else None for ck in cks] for r, cks in sources.items()
            },
        }
    recorded = {role: checkpoint_of(dep) for role, dep in j.deps}
    checkpoints = {r: root / ck.path if ck else None for r, ck in recorded.items()}
    weights = checkpoints.get("weights")
    return {
        "key": j.key,
        "kind": j.kind,
        "config": j.config,
        **settings,
        "artifact_root": str(root),
        "checkpoints": {r: str(p) if p else None for r, p in checkpoints.items()},
        "checkpoint_sha256": {r: ck.sha256 for r, ck in recorded.items() if ck},
        "checkpoint": str(weights) if weights else None,
    }


def _record_all(store, finished, prov, owner, summary, emit, n_running) -> dict[str, str]:
    """Commit the outcomes of one poll; returns each run's status now, as far as it is known.

    Two or more results without staged checkpoint files (evaluations, trainings that wrote
    none) are recorded in one transaction (`Store.record_results`: all of them or none). If
    that fails, nothing of it was written and each is recorded alone, as every other outcome
    is, in a transaction of its own: a failure fails only the job it belongs to.
    """
    batch = [
        (j, o)
        for j, o in finished
        if o["ok"] and not any(ck.get("staged") for ck in o["result"].get("checkpoints", []))
    ]
    status: dict[str, str] = {}
    if len(batch) > 1:
        try:
            store.record_results(
                [(j.key, o["result"], _run_prov(prov, j)) for j, o in batch], owner=owner
            )
        except Exception:  # noqa: BLE001 - nothing of the batch is written: one by one below
            batch = []
        for j, o in batch:
            summary.ran += 1
            status[j.key] = "done"
            emit("done", {"job": j, "result": o["result"], "running": n_running})
    for j, outcome in finished:
        if j.key not in status:
            status[j.key] = _record(store, j, outcome, prov, owner, summary, emit, n_running)
    return status


def _run_prov(prov: dict, j: Job) -> dict:
    return run_provenance(prov, j.agent_kind, (j.config.get("env") or {}).get("kind"))


def _record(store, j, outcome, prov, owner, summary, emit, n_running) -> str:
    """Commit one job's outcome. A failure while recording fails that job, never the sweep.
    Returns the run's status now ("running": another coordinator took its lease over)."""
    prov = _run_prov(prov, j)
    try:
        if outcome["ok"]:
            store.record_result(j.key, outcome["result"], prov, owner=owner)
            summary.ran += 1
            emit("done", {"job": j, "result": outcome["result"], "running": n_running})
            return "done"
        error = outcome["error"]
    except LeaseLost as exc:
        emit("lease_lost", {"job": j, "error": exc.line(), "running": n_running})
        return "running"
    except Exception as exc:  # noqa: BLE001 - e.g. a value the database refuses
        error = (
            f"recording the result failed: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        )
    try:
        store.record_failure(j.key, error, prov, owner=owner)
    except LeaseLost:
        return "running"
    summary.failed.append((j, error))
    emit("failed", {"job": j, "error": error, "running": n_running})
    return "failed"
