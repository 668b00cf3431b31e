"""A Ray executor: the coordinator's jobs computed on a Ray cluster (`tram sweep --executor ray`).

It implements the executor calls of `tram.runner.executors` (`submit / poll / cancel / shutdown`
and `slots`): one Ray task per job, each asking for one CPU (`num_cpus=1`) and running one
thread (Ray sets OMP_NUM_THREADS to a task's CPUs; before its first job a worker process runs
the coordinator's `init_worker`, which sets the other thread variables and torch's threads to
1 and preloads the sweep's kinds). `slots` is the cluster's CPU count (re-read
every few seconds, so nodes that join are used), or a cap (`--workers`).

The coordinator stays the only database writer: a task returns the job function's outcome dict
({"ok": True, "result": ...} or {"ok": False, "error": traceback}, the same as in the local
pool) and the coordinator records it. `poll` waits on the tasks with `ray.wait(timeout)`, so
results stream back as they finish. Progress is coarse: a task counts its episodes and env
steps and they arrive with its result, as `Progress` events just before its `Finished` one.

Failures are the local pool's, plus bounded retries of lost workers:
- an exception in a job is a failed job with its traceback, never retried (the job function
  catches it and returns {"ok": False, ...}; anything that still escapes is not retried either:
  `retry_exceptions=False`);
- a task whose worker process or node dies (kill -9, the kernel's OOM killer, a lost node) is
  run again by Ray up to `max_retries` times (`MAX_RETRIES`; the job's lease is held meanwhile,
  by the coordinator's heartbeats); after that the job fails with a one-line reason (a worker
  that Ray's own memory monitor kills is retried by Ray's `task_oom_retries` instead);
- a coordinator (the Ray driver) that is killed takes its tasks with it (Ray ends the tasks of
  a driver that is gone); their leases name this host and a dead pid, so the next sweep takes
  them back at once and runs them, and nothing finished is recomputed.

Checkpoints move through the artifact root, a path shared by every node, never through Ray's
object store. The store records checkpoints as paths relative to the artifact root, and a
training's worker writes its staged checkpoint there, which the coordinator then moves into
place in the transaction that records the run; an evaluation's worker reads its weights there.
So every node must have the artifact root mounted at the same path as the coordinator (an NFS
or other shared file system); a task on a node without it fails with a one-line error instead
of writing where the coordinator cannot see. Sending checkpoints through the object store
instead would put every large checkpoint through the head node's memory, and the coordinator
would have to write each one to disk itself. The payload's paths (`artifact_root`,
`checkpoint`, `checkpoints`, `sources`) are absolute: the store resolves its artifact root.

The workers run the code installed on their node: each node needs the same tram (and plug-ins)
as the coordinator, whose code version the runs record. Where the coordinator has TRAM_*
variables (TRAM_PLUGINS) or a PYTHONPATH, its workers start with them, as a Ray runtime
environment (`env_vars`; `import tram` reads the plug-ins, so they must be there when a worker
starts); without, the workers start in the cluster's own environment, which saves a few
seconds of each worker's start-up (Ray starts workers of a runtime environment on demand).
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from tram.errors import TramError
from tram.runner.executors import Event, Finished, JobFunction, Progress

#: How many times Ray runs a task again after its worker process or node died.
MAX_RETRIES = 2
#: Seconds between readings of the cluster's CPU count (`slots`).
SLOTS_REFRESH_S = 5.0
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")
#: The coordinator's own settings: no worker reads them.
COORDINATOR_VARS = ("TRAM_DB", "TRAM_ARTIFACTS", "TRAM_LEASE_TIMEOUT")

#: Per worker process: whether it is set up for the sweep (a Ray worker serves one driver).
_WORKER_STATE: dict[str, bool] = {}


def worker_env(environ: dict[str, str] | None = None) -> dict[str, str] | None:
    """The variables the workers need from the coordinator's environment, None where there
    are none: the TRAM_* variables (TRAM_PLUGINS) and the PYTHONPATH (its entries absolute:
    workers start in another folder), with one thread each."""
    environ = dict(os.environ if environ is None else environ)
    env = {k: v for k, v in environ.items() if k.startswith("TRAM_") and k not in COORDINATOR_VARS}
    path = [os.path.abspath(p) for p in environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if path:
        env["PYTHONPATH"] = os.pathsep.join(path)
    return {**{var: "1" for var in THREAD_VARS}, **env} if env else None


def run_task(
    fn: JobFunction, init: Callable[[], None] | None, payload: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, int]]:
    """The Ray task: one job in a worker process; (the job's outcome, its progress counts).
    A worker runs `init` before its first job."""
    if not _WORKER_STATE.get("ready"):
        if init is not None:
            init()
        _WORKER_STATE["ready"] = True
    root = payload.get("artifact_root")
    if root and not os.path.isdir(root):
        return {
            "ok": False,
            "error": f"the artifact root {root} does not exist on Ray node {socket.gethostname()}"
            " (mount the coordinator's artifact root at the same path on every node)",
        }, {}
    counts: dict[str, int] = {}

    def report(name: str, n: int) -> None:
        counts[name] = counts.get(name, 0) + n

    return fn(payload, report), counts


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise TramError(
            f"--executor ray needs Ray, which is not installed here ({exc})",
            "pip install 'tram[ray]'",
        ) from None
    return ray


def _check_reachable(address: str | None, timeout_s: float = 5.0) -> None:
    """A HOST:PORT that nothing listens on fails at once: `ray.init` would retry for minutes."""
    host, sep, port = (address or "").rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", "local", a ray:// client address, or none: Ray's own lookup
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise TramError(
            f"no Ray cluster answers at {address} ({exc.strerror or exc})",
            "start its head with `ray start --head --port PORT`, or give --address auto",
        ) from None


def _first_line(exc: BaseException, limit: int = 200) -> str:
    lines = str(exc).strip().splitlines()
    return (lines[0] if lines else "")[:limit]


class RayExecutor:
    """Jobs as Ray tasks on the cluster at `address` ("auto", "HOST:PORT", "ray://..."; None:
    $RAY_ADDRESS, else the latest cluster started on this machine, else a new local one)."""

    def __init__(
        self,
        fn: JobFunction,
        init: Callable[[], None] | None = None,
        *,
        address: str | None = None,
        max_slots: int | None = None,
        max_retries: int = MAX_RETRIES,
    ):
        ray = self.ray = _import_ray()
        self.fn, self.init = fn, init
        self.address, self.max_slots, self.max_retries = address, max_slots, max_retries
        self.tasks: dict[Any, str] = {}  # ObjectRef -> token
        env = worker_env()
        _check_reachable(address)
        previous = signal.getsignal(signal.SIGTERM) if _main_thread() else None
        try:
            ray.init(
                address=address,
                runtime_env={"env_vars": env} if env else None,
                include_dashboard=False,
                logging_level=logging.WARNING,
            )
        except Exception as exc:  # noqa: BLE001 - ConnectionError, an auth error, a bad address
            raise TramError(
                f"cannot connect to the Ray cluster at {address or 'the default address'}: "
                f"{type(exc).__name__}: {_first_line(exc)}",
                "start one with `ray start --head`, or give --address HOST:PORT of its head",
            ) from None
        finally:
            if previous is not None:  # ray.init's own SIGTERM handler: the coordinator's rules
                signal.signal(signal.SIGTERM, previous)
        self._task = ray.remote(run_task).options(
            num_cpus=1, max_retries=max_retries, retry_exceptions=False
        )
        self._slots, self._slots_at = 0, float("-inf")

    @property
    def slots(self) -> int:
        now = time.monotonic()
        if now - self._slots_at > SLOTS_REFRESH_S:
            try:
                cpus = int(self._call(self.ray.cluster_resources).get("CPU", 0))
            except Exception:  # noqa: BLE001 - the head is busy: keep the last count
                cpus = self._slots
            self._slots = max(1, cpus if self.max_slots is None else min(cpus, self.max_slots))
            self._slots_at = now
        return self._slots

    def submit(self, token: str, payload: dict[str, Any]) -> None:
        root = payload.get("artifact_root")
        if root:
            if not os.path.isabs(root):
                raise ValueError(f"artifact_root must be absolute for Ray workers: {root}")
            os.makedirs(root, exist_ok=True)  # where a fresh database's first training writes
        self.tasks[self._task.remote(self.fn, self.init, payload)] = token

    def poll(self, timeout: float) -> list[Event]:
        """The tasks finished within `timeout` seconds, as soon as one is."""
        if not self.tasks:
            return []
        refs = list(self.tasks)
        ready, _ = self._call(self.ray.wait, refs, num_returns=1, timeout=timeout)
        if ready:  # and every other one finished meanwhile
            ready, _ = self._call(self.ray.wait, refs, num_returns=len(refs), timeout=0)
        events: list[Event] = []
        for ref in ready:
            token = self.tasks.pop(ref)
            outcome, counts = self._result(ref)
            events += [Progress(token, name, n) for name, n in counts.items() if n]
            events.append(Finished(token, outcome))
        return events

    def _result(self, ref) -> tuple[dict[str, Any], dict[str, int]]:
        exc_types = self.ray.exceptions
        try:
            return self._call(self.ray.get, ref)
        except exc_types.RayTaskError as exc:  # raised in the task, outside the job function
            return {"ok": False, "error": f"the Ray task raised: {exc}"}, {}
        except exc_types.RayError as exc:
            died = (
                exc_types.WorkerCrashedError,
                exc_types.NodeDiedError,
                exc_types.LocalRayletDiedError,
                exc_types.OutOfMemoryError,
                exc_types.ObjectLostError,
            )
            what = f"{type(exc).__name__}: {_first_line(exc)}"
            if isinstance(exc, died):
                error = (
                    f"the Ray worker running this job died on each of its "
                    f"{self.max_retries + 1} attempts ({what})"
                )
            else:
                error = f"Ray could not run this job ({what})"
            return {"ok": False, "error": error}, {}

    @staticmethod
    def _call(fn: Callable, *args, **kwargs):
        """A Ray call that may wait. Ray turns the exception of a signal handler run meanwhile
        into a plain KeyboardInterrupt; this raises the handler's own instead, so that the
        coordinator's SIGTERM (`Terminated`) does not read as Ctrl-C."""
        handler = signal.getsignal(signal.SIGTERM) if _main_thread() else None
        if not callable(handler):
            return fn(*args, **kwargs)
        raised: list[BaseException] = []

        def keep(signum, frame):
            try:
                handler(signum, frame)
            except BaseException as exc:
                raised.append(exc)
                raise

        signal.signal(signal.SIGTERM, keep)
        try:
            return fn(*args, **kwargs)
        except KeyboardInterrupt:
            if raised:
                raise raised[0] from None
            raise
        finally:
            if signal.getsignal(signal.SIGTERM) is keep:  # else the handler changed it itself
                signal.signal(signal.SIGTERM, handler)

    def cancel(self, token: str) -> None:
        for ref, t in list(self.tasks.items()):
            if t == token:
                self._cancel(ref)
                del self.tasks[ref]

    def _cancel(self, ref) -> None:
        try:
            self.ray.cancel(ref, force=True)  # kills the worker: a job is not interruptible
        except Exception:  # noqa: BLE001 - finished or gone meanwhile
            pass

    def shutdown(self, kill: bool = False) -> None:
        """Cancel what still runs (their leases are the coordinator's to release) and leave the
        cluster; a local cluster that `ray.init` started here stops with it."""
        for ref in list(self.tasks):
            self._cancel(ref)
        self.tasks.clear()
        self.ray.shutdown()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
