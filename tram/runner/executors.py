"""Executors: where jobs compute. The coordinator submits payloads and polls for events; it
stays the only database writer, whichever executor runs the jobs.

An executor implements `submit(token, payload)`, `poll(timeout) -> [event]`, `cancel(token)`,
`shutdown(kill)` and `slots` (how many jobs it runs at once). Events are `Progress` (episodes or
env steps done, for the progress display) and `Finished` (the job's outcome dict,
{"ok": True, "result": ...} or {"ok": False, "error": traceback}). Two implementations now:
`InProcessExecutor` (workers=0: debugging, profiling) and `LocalProcessExecutor` (spawned
single-thread worker processes, one job each at a time). A Ray executor will implement the same
four calls.

The local pool gives each worker its own pipe, so it always knows which job a worker runs: a
worker that dies (killed, out of memory) fails exactly that job, and a fresh worker replaces it.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import signal
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol


@dataclass(frozen=True)
class Progress:
    token: str
    name: str  # "episodes" | "env_steps"
    n: int


@dataclass(frozen=True)
class Finished:
    token: str
    outcome: dict[str, Any]


Event = Progress | Finished
#: The function a worker runs: (payload, report(name, n)) -> outcome dict.
JobFunction = Callable[[dict[str, Any], Callable[[str, int], None]], dict[str, Any]]


class Executor(Protocol):
    slots: int

    def submit(self, token: str, payload: dict[str, Any]) -> None: ...

    def poll(self, timeout: float) -> list[Event]: ...

    def cancel(self, token: str) -> None: ...

    def shutdown(self, kill: bool = False) -> None: ...


class InProcessExecutor:
    """Runs each job in this process, one at a time, when polled."""

    slots = 1

    def __init__(self, fn: JobFunction):
        self.fn = fn
        self.queue: deque[tuple[str, dict]] = deque()

    def submit(self, token: str, payload: dict[str, Any]) -> None:
        self.queue.append((token, payload))

    def poll(self, timeout: float) -> list[Event]:
        if not self.queue:
            return []
        token, payload = self.queue.popleft()
        events: list[Event] = []
        outcome = self.fn(payload, lambda name, n: events.append(Progress(token, name, n)))
        return events + [Finished(token, outcome)]

    def cancel(self, token: str) -> None:
        self.queue = deque((t, p) for t, p in self.queue if t != token)

    def shutdown(self, kill: bool = False) -> None:
        self.queue.clear()


def _die_with_parent() -> None:
    """Linux: a worker gets SIGKILL when the coordinator dies, even by kill -9."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:  # pragma: no cover - not Linux
        pass


def _worker_main(conn: Connection, fn: JobFunction, init: Callable[[], None] | None) -> None:
    _die_with_parent()
    # Ctrl-C and SIGTERM (which systemd sends to the whole group) are the coordinator's to
    # handle: it ends its workers itself, after releasing their jobs' leases
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if init is not None:
        init()
    while True:
        payload = conn.recv()
        if payload is None:
            return
        outcome = fn(payload, lambda name, n: conn.send(("progress", name, n)))
        conn.send(("finished", outcome))


@dataclass
class _Worker:
    process: Any
    conn: Connection
    token: str | None = None


class LocalProcessExecutor:
    """A pool of spawned worker processes on this machine, one job per worker at a time."""

    def __init__(self, workers: int, fn: JobFunction, init: Callable[[], None] | None = None):
        self.slots = max(1, workers)
        self.fn, self.init = fn, init
        self.ctx = mp.get_context("spawn")  # fresh interpreters: no forked torch or SQLite state
        self.workers: list[_Worker] = []

    def _spawn(self) -> _Worker:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker_main, args=(child, self.fn, self.init), daemon=True)
        proc.start()
        child.close()
        w = _Worker(proc, parent)
        self.workers.append(w)
        return w

    def submit(self, token: str, payload: dict[str, Any]) -> None:
        idle = [w for w in self.workers if w.token is None]
        if not idle and len(self.workers) >= self.slots:
            raise RuntimeError("no free worker: submit at most `slots` jobs at once")
        w = idle[0] if idle else self._spawn()
        w.token = token
        w.conn.send(payload)

    def poll(self, timeout: float) -> list[Event]:
        busy = [w for w in self.workers if w.token is not None]
        if not busy:
            return []
        ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout))
        events: list[Event] = []
        for w in busy:
            if w.conn in ready or w.process.sentinel in ready:
                events += self._read(w)
        return events

    def _read(self, w: _Worker) -> list[Event]:
        events: list[Event] = []
        try:
            while w.token is not None and w.conn.poll():
                msg = w.conn.recv()
                if msg[0] == "progress":
                    events.append(Progress(w.token, msg[1], msg[2]))
                else:
                    events.append(Finished(w.token, msg[1]))
                    w.token = None
        except (EOFError, OSError):
            pass
        if w.token is not None and not w.process.is_alive():
            w.process.join()
            events.append(
                Finished(
                    w.token,
                    {
                        "ok": False,
                        "error": f"worker process died (exit code {w.process.exitcode}) "
                        "while running this job",
                    },
                )
            )
            self._discard(w)
        return events

    def _discard(self, w: _Worker) -> None:
        w.token = None
        if w.process.is_alive():
            w.process.kill()
        w.process.join()
        w.conn.close()
        self.workers.remove(w)

    def cancel(self, token: str) -> None:
        for w in list(self.workers):
            if w.token == token:
                self._discard(w)

    def shutdown(self, kill: bool = False) -> None:
        for w in list(self.workers):
            if kill or w.token is not None:
                w.process.kill()
            else:
                try:
                    w.conn.send(None)
                except OSError:
                    w.process.kill()
        for w in self.workers:
            w.process.join(timeout=10)
            w.conn.close()
        self.workers.clear()
