"""The planner and the coordinator on a plan of 100,000 jobs whose workers return at once.

    python bench/bench_coordinator_scale.py [--jobs 100000] [--slots 64]
                                            [--backends sqlite postgresql] [--quick]

A plan of `--jobs` jobs (a trained agent's train and eval jobs, the eval needing the train's
checkpoint, and two scripted agents' evals, per seed: 4 jobs a seed) goes the way `tram sweep`
takes it: `plan()` over an experiments.toml, `add_sweep` (runs, sweep links, run_deps), then
`run_jobs` on an executor of `--slots` slots whose jobs finish the moment they are polled (a
no-op worker: one episode, or one metric for a training), so what is timed is the planner,
the database and the coordinator alone: claims under a lease, the wait for dependencies,
payloads, and the recording of each result with its provenance. Printed: plan and add_sweep
rates, then jobs recorded per second and the ratio to the 2,000 jobs/s target, and to the
baseline timed in the same process: the store's per-job calls (`claim`, `record_result`, one
transaction each) in a plain loop on a fresh database. Every job must have run exactly once
(the executor counts executions; `runs.attempts` is 1 everywhere) or the script exits 1.

Backends: SQLite (a file in a temp folder) and PostgreSQL: a throwaway server started from the
distribution's binaries as tests/pg_server.py does (fsync off), or the server of
$TRAM_BENCH_PG_URL (a database on it this user may create databases beside; new ones are made
and dropped there). Without either, PostgreSQL is skipped with the reason.

On a 2-core AMD EPYC (KVM) shared with other work (load average ~8), Python 3.11.7,
SQLAlchemy 2.1.10, SQLite 3.40.1, PostgreSQL 15 (fsync off), 100,000 jobs, 64 slots: SQLite
725 jobs/s wall, 2,318 per CPU-second of the coordinator (baseline loop 46/s, 15.9x);
PostgreSQL 439 jobs/s wall, 2,522 per coordinator CPU-second (server CPU not counted; the
baseline 22/s, 20.2x). Wall rates there are what a third of a core gives; "per cpu-s" is
the rate of a coordinator with a core of its own.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import sqlalchemy  # noqa: E402

TARGET = 2000.0  # jobs recorded per second

TOML = """
[profiles.bench]
eval_episodes = 1
eval_batch = 1
train_env_steps = 100
[scenarios.s]
env = "paperD"
params = {{ n_cars = 2 }}
[agents.learner]
kind = "dqn"
params = {{ observation = "oracle" }}
[agents.yield]
kind = "always_yield"
[agents.go]
kind = "always_take_way"
[experiments.scale]
agents = ["learner", "yield", "go"]
scenarios = ["s"]
seeds = {seeds}
profile = "bench"
"""

PROV = {"code_version": "bench", "code_dirty": False, "packages": {}, "host": "bench"}


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    return platform.processor() or platform.machine()


def no_op_result(payload: dict[str, Any]) -> dict[str, Any]:
    """What a worker that computes nothing returns: a one-episode evaluation, or a training
    with one metric and no checkpoint."""
    if payload["kind"] == "train":
        return {"wall_time_s": 0.0, "summary": {}, "metrics": [(0, "loss", 0.0)]}
    return {
        "wall_time_s": 0.0,
        "summary": {"episodes": 1},
        "episodes": {
            "seed": 0,
            "index": [0],
            "outcome": ["goal"],
            "return": [1.0],
            "steps": [1],
            "time": [1.0],
            "success": [True],
        },
        "metrics": [],
    }


class NoOpExecutor:
    """`slots` workers whose jobs are finished when polled; counts executions per key."""

    def __init__(self, slots: int):
        self.slots = slots
        self.queue: list[tuple[str, dict]] = []
        self.executions: Counter[str] = Counter()

    def submit(self, token: str, payload: dict[str, Any]) -> None:
        if len(self.queue) >= self.slots:
            raise RuntimeError("no free slot")
        self.queue.append((token, payload))

    def poll(self, timeout: float):
        from tram.runner.executors import Finished

        done, self.queue = self.queue, []
        self.executions.update(token for token, _ in done)
        return [Finished(t, {"ok": True, "result": no_op_result(p)}) for t, p in done]

    def cancel(self, token: str) -> None:
        self.queue = [(t, p) for t, p in self.queue if t != token]

    def shutdown(self, kill: bool = False) -> None:
        self.queue = []


class Backend:
    """Fresh empty databases of one kind: `new()` returns a URL."""

    def __init__(self, name: str, folder: Path):
        self.name, self.folder = name, folder
        self.n = 0
        self.server = None
        self.admin_url: str | None = None
        self.made: list[str] = []

    def start(self) -> str | None:
        """None when ready; else why this backend cannot run here."""
        if self.name == "sqlite":
            return None
        try:
            import psycopg  # noqa: F401
        except ImportError:
            return "psycopg is not installed"
        if url := os.environ.get("TRAM_BENCH_PG_URL"):
            self.admin_url = url
            return None
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
        try:
            import pg_server
        except ImportError as exc:  # pytest, which tests/pg_server.py imports
            return f"cannot import tests/pg_server.py ({exc})"
        if reason := pg_server.missing():
            return reason
        server = pg_server.PgServer(pg_server._bin_dir(), "postgres" if os.geteuid() == 0 else None)
        try:
            server.start()
        except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
            server.stop()
            return f"the server did not start: {exc}"
        self.server = server
        self.admin_url = server.url("postgres")
        return None

    def new(self) -> str:
        self.n += 1
        if self.name == "sqlite":
            return f"sqlite:///{self.folder / f'bench{self.n}.db'}"
        name = f"tram_bench_{os.getpid()}_{self.n}"
        eng = sqlalchemy.create_engine(self.admin_url, isolation_level="AUTOCOMMIT")
        with eng.connect() as c:
            c.exec_driver_sql(f"CREATE DATABASE {name}")
        eng.dispose()
        self.made.append(name)
        return str(sqlalchemy.engine.make_url(self.admin_url).set(database=name))

    def stop(self) -> None:
        if self.server is not None:
            self.server.stop()
            return
        if self.admin_url and self.made:
            eng = sqlalchemy.create_engine(self.admin_url, isolation_level="AUTOCOMMIT")
            with eng.connect() as c:
                for name in self.made:
                    with contextlib.suppress(sqlalchemy.exc.DBAPIError):
                        c.exec_driver_sql(f"DROP DATABASE {name}")
            eng.dispose()


def make_plan(folder: Path, n_jobs: int):
    from tram.config import load_experiments
    from tram.runner.plan import plan

    exp = folder / f"experiments-{n_jobs}.toml"
    exp.write_text(TOML.format(seeds=list(range(max(1, n_jobs // 4)))))
    t0 = time.perf_counter()
    jobs = plan(load_experiments(exp), "scale")
    return jobs, time.perf_counter() - t0


def add_sweep(store, jobs) -> float:
    t0 = time.perf_counter()
    store.add_sweep(
        "scale", "bench", "sha", "bench", [j.row() for j in jobs],
        deps=[d for j in jobs for d in j.dep_rows()],
    )  # fmt: skip
    return time.perf_counter() - t0


def baseline(url: str, jobs) -> float:
    """Jobs/s of the store's per-job calls in a loop: claim, record_result (one each): what
    the coordinator did per job before it claimed and recorded in batches."""
    from tram.store import open_store

    store = open_store(url)
    add_sweep(store, jobs)
    t0 = time.perf_counter()
    for j in jobs:  # trainings come first in a plan: an eval's dependency is done before it
        assert store.claim(j.key, "bench:1:base", "bench")
        store.record_result(j.key, no_op_result({"kind": j.kind}), PROV, owner="bench:1:base")
    rate = len(jobs) / (time.perf_counter() - t0)
    store.close()
    return rate


def coordinate(url: str, jobs, slots: int) -> tuple[float, float, float, NoOpExecutor, Any]:
    """(add_sweep seconds, run_jobs seconds, and CPU seconds of this process, the executor, the
    summary) on a new database."""
    from tram.runner.coordinator import run_jobs
    from tram.store import open_store

    store = open_store(url)
    t_add = add_sweep(store, jobs)
    executor = NoOpExecutor(slots)
    t0, c0 = time.perf_counter(), time.process_time()
    summary = run_jobs(store, jobs, workers=0, eval_batch=1, executor=executor)
    t_run, c_run = time.perf_counter() - t0, time.process_time() - c0
    store.close()
    return t_add, t_run, c_run, executor, summary


def check_once(url: str, jobs, executor: NoOpExecutor, summary) -> list[str]:
    """What went wrong: jobs not run exactly once, runs not done once each."""
    problems = []
    if summary.ran != len(jobs) or summary.failed or summary.blocked:
        problems.append(
            f"summary: ran {summary.ran} of {len(jobs)}, failed {len(summary.failed)}, "
            f"blocked {len(summary.blocked)}"
        )
    runs_twice = [k for k, n in executor.executions.items() if n != 1]
    if runs_twice or len(executor.executions) != len(jobs):
        problems.append(
            f"executions: {len(executor.executions)} keys, {len(runs_twice)} more than once"
        )
    eng = sqlalchemy.create_engine(url)
    with eng.connect() as c:
        got = c.exec_driver_sql(
            "select status, min(attempts), max(attempts), count(*) from runs group by status"
        ).all()
    eng.dispose()
    if [tuple(r) for r in got] != [("done", 1, 1, len(jobs))]:
        problems.append(f"runs by status (status, min/max attempts, count): {got}")
    return problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=100_000, help="jobs in the plan")
    ap.add_argument("--baseline-jobs", type=int, default=4000, help="jobs of the baseline loop")
    ap.add_argument("--slots", type=int, default=64, help="jobs the executor runs at once")
    ap.add_argument("--backends", nargs="+", default=["sqlite", "postgresql"])
    ap.add_argument("--quick", action="store_true", help="--jobs 400 --baseline-jobs 100")
    args = ap.parse_args()
    if args.quick:
        args.jobs, args.baseline_jobs = 400, 100
    print(
        f"{cpu_name()}; python {platform.python_version()}, sqlalchemy {sqlalchemy.__version__}"
        f", sqlite {__import__('sqlite3').sqlite_version}"
    )
    folder = Path(tempfile.mkdtemp(prefix="tram-bench-scale-"))
    os.environ["TRAM_ARTIFACTS"] = str(folder / "artifacts")  # a server database needs one
    (folder / "artifacts").mkdir()
    jobs, t_plan = make_plan(folder, args.jobs)
    n = len(jobs)
    print(
        f"plan: {n:,} jobs ({sum(j.kind == 'train' for j in jobs):,} trainings) in "
        f"{t_plan:.2f} s, {n / t_plan:,.0f} jobs/s; executor: {args.slots} no-op slots"
    )
    print(
        f"{'backend':10s} {'add_sweep/s':>12s} {'baseline/s':>11s} {'coordinator/s':>14s} "
        f"{'/target':>8s} {'/baseline':>10s} {'per cpu-s':>12s}"
    )
    failed = False
    for name in args.backends:
        backend = Backend(name, folder)
        if reason := backend.start():
            print(f"{name:10s} skipped: {reason}")
            continue
        try:
            base = baseline(backend.new(), make_plan(folder, args.baseline_jobs)[0])
            url = backend.new()
            t_add, t_run, c_run, executor, summary = coordinate(url, jobs, args.slots)
            rate = n / t_run
            print(
                f"{name:10s} {n / t_add:12,.0f} {base:11,.0f} {rate:14,.0f} "
                f"{rate / TARGET:7.2f}x {rate / base:9.2f}x {n / c_run:12,.0f}"
            )
            for p in check_once(url, jobs, executor, summary):
                print(f"  NOT EXACTLY ONCE on {name}: {p}")
                failed = True
        finally:
            backend.stop()
        sys.stdout.flush()
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
