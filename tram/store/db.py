"""Opening the results database and the few transactions the coordinator needs.

SQLite is the embedded default (WAL mode so readers such as `tram report` never block the
sweep's writer, plus a busy timeout); any SQLAlchemy URL works. Only the sweep coordinator
writes: each finished job's episodes, metrics, checkpoints and `done` status are committed in
one transaction, so a killed sweep never leaves half a result.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from sqlalchemy import create_engine, event, inspect, select, update
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from tram.errors import StoreError
from tram.store.models import Base, Checkpoint, Episode, Meta, Metric, Run, Sweep, SweepRun

#: Bump when a table or column changes; older databases are refused, never migrated silently.
SCHEMA_VERSION = "1"
DEFAULT_DB_PATH = Path("results") / "tram.db"


def default_url() -> str:
    return os.environ.get("TRAM_DB") or f"sqlite:///{DEFAULT_DB_PATH}"


def now() -> datetime:
    return datetime.now(timezone.utc).replace(tzinfo=None)


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA busy_timeout=30000")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.close()


def _engine(url: str) -> Engine:
    try:
        if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
            Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, future=True)
    except (ArgumentError, ImportError) as exc:
        raise StoreError(f"cannot use database URL {url!r}: {exc}",
                         "pass an SQLAlchemy URL such as sqlite:///results/tram.db") from None
    if engine.dialect.name == "sqlite":
        event.listen(engine, "connect", _sqlite_pragmas)
    return engine


class Store:
    """A handle on one results database."""

    def __init__(self, engine: Engine, url: str):
        self.engine = engine
        self.url = url
        self.sessions = sessionmaker(engine, expire_on_commit=False)

    # --- sweeps and planning -----------------------------------------------------------
    def add_sweep(self, name: str, profile: str, experiments_sha256: str, code_version: str,
                  run_rows: list[dict[str, Any]]) -> int:
        """Record a sweep and insert its runs as pending where they are not yet known."""
        with self.sessions.begin() as s:
            sweep = Sweep(name=name, profile=profile, experiments_sha256=experiments_sha256,
                          created_at=now(), code_version=code_version)
            s.add(sweep)
            s.flush()
            keys = [r["key"] for r in run_rows]
            known = set()
            for chunk in _chunks(keys, 500):
                known |= set(s.scalars(select(Run.key).where(Run.key.in_(chunk))))
            for row in run_rows:
                if row["key"] not in known:
                    s.add(Run(status="pending", attempts=0, **row))
                    known.add(row["key"])
                s.add(SweepRun(sweep_id=sweep.id, run_key=row["key"]))
            return sweep.id

    def statuses(self, keys: Iterable[str]) -> dict[str, str]:
        out: dict[str, str] = {}
        with self.sessions() as s:
            for chunk in _chunks(list(keys), 500):
                out.update(s.execute(select(Run.key, Run.status).where(Run.key.in_(chunk))).all())
        return out

    def release_stale(self, host: str) -> int:
        """Runs left 'running' by a coordinator that no longer lives go back to pending."""
        released = 0
        with self.sessions.begin() as s:
            for run in s.scalars(select(Run).where(Run.status == "running")):
                alive = run.host == host and run.owner_pid is not None and _pid_alive(run.owner_pid)
                if not alive:
                    run.status, run.owner_pid = "pending", None
                    released += 1
        return released

    def mark_running(self, key: str, host: str, pid: int) -> None:
        with self.sessions.begin() as s:
            s.execute(update(Run).where(Run.key == key).values(
                status="running", host=host, owner_pid=pid, started_at=now(),
                attempts=Run.attempts + 1))

    def mark_pending(self, keys: Iterable[str]) -> None:
        with self.sessions.begin() as s:
            for chunk in _chunks(list(keys), 500):
                s.execute(update(Run).where(Run.key.in_(chunk), Run.status == "running")
                          .values(status="pending", owner_pid=None))

    def record_failure(self, key: str, error: str, provenance: dict[str, Any]) -> None:
        with self.sessions.begin() as s:
            s.execute(update(Run).where(Run.key == key).values(
                status="failed", error=error, ended_at=now(), owner_pid=None, **provenance))

    def record_result(self, key: str, result: dict[str, Any], provenance: dict[str, Any]) -> None:
        """Commit a job's episodes, metrics, checkpoint and done status in one transaction."""
        with self.sessions.begin() as s:
            # A retried job replaces whatever a failed attempt may have left.
            for model in (Episode, Metric, Checkpoint):
                s.query(model).filter(model.run_key == key).delete()
            eps = result.get("episodes")
            if eps is not None:
                s.bulk_insert_mappings(Episode, [
                    {"run_key": key, "index": int(i), "seed": int(eps["seed"]),
                     "outcome": o, "episode_return": float(r), "steps": int(n),
                     "time_s": float(t), "success_time_s": float(t) if o in ("goal", "safe_stop")
                     else None}
                    for i, o, r, n, t in zip(eps["index"], eps["outcome"], eps["return"],
                                             eps["steps"], eps["time"])])
            s.bulk_insert_mappings(Metric, [
                {"run_key": key, "step": int(st), "name": n, "value": float(v)}
                for st, n, v in result.get("metrics", [])])
            for ck in result.get("checkpoints", []):
                s.add(Checkpoint(run_key=key, path=ck["path"], sha256=ck["sha256"],
                                 bytes=ck["bytes"], created_at=now()))
            s.execute(update(Run).where(Run.key == key).values(
                status="done", error=None, ended_at=now(), owner_pid=None,
                wall_time_s=result.get("wall_time_s"), summary=result.get("summary"),
                **provenance))

    def forget(self, keys: list[str]) -> list[str]:
        """Delete runs with their episodes, metrics and checkpoint rows, in one transaction.

        Returns the checkpoint files the runs owned (the caller removes them). The next sweep
        that plans these runs computes them again: the way to redo work after a code fix.
        """
        files: list[str] = []
        with self.sessions.begin() as s:
            for chunk in _chunks(keys, 500):
                files += list(s.scalars(select(Checkpoint.path)
                                        .where(Checkpoint.run_key.in_(chunk))))
                for model in (Episode, Metric, Checkpoint, SweepRun):
                    s.query(model).filter(model.run_key.in_(chunk)).delete(
                        synchronize_session=False)
                s.query(Run).filter(Run.key.in_(chunk)).delete(synchronize_session=False)
        return files

    # --- reading --------------------------------------------------------------------
    def session(self) -> Session:
        return self.sessions()

    def checkpoint_of(self, key: str) -> Checkpoint | None:
        with self.sessions() as s:
            return s.scalars(select(Checkpoint).where(Checkpoint.run_key == key)
                             .order_by(Checkpoint.id.desc())).first()

    def close(self) -> None:
        """Settle the file on disk: checkpoint SQLite's WAL and close the pooled connections.

        Without it the connections live until the garbage collector finalizes the engine, and
        the last one's close then checkpoints the WAL into the file at an arbitrary later time.
        PASSIVE never waits on other processes' readers or writers.
        """
        if self.engine.dialect.name == "sqlite":
            with self.engine.connect() as c:
                c.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")
        self.engine.dispose()


def _chunks(items: list, n: int):
    for i in range(0, len(items), n):
        yield items[i:i + n]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def open_store(url: str | None = None, create: bool = True) -> Store:
    """Open (and on first use create) a results database, refusing other schema versions."""
    url = url or default_url()
    engine = _engine(url)
    try:
        insp = inspect(engine)
        tables = set(insp.get_table_names())
    except OperationalError as exc:
        raise StoreError(f"cannot open database {url}: {exc.orig}",
                         "check the path or URL passed with --db / TRAM_DB") from None
    if not tables:
        if not create:
            raise StoreError(f"database {url} is empty", "run `tram sweep NAME` first")
        Base.metadata.create_all(engine)
        with Session(engine) as s, s.begin():
            s.add(Meta(key="schema_version", value=SCHEMA_VERSION))
        return Store(engine, url)
    if "meta" not in tables:
        raise StoreError(f"database {url} is not a tram database (no meta table)",
                         "point --db / TRAM_DB at a tram database or a new file")
    with Session(engine) as s:
        row = s.get(Meta, "schema_version")
    found = row.value if row else "unknown"
    if found != SCHEMA_VERSION:
        raise StoreError(f"database {url} has schema version {found}, this tram needs "
                         f"{SCHEMA_VERSION}",
                         "use a new --db file, or the tram version that wrote it")
    return Store(engine, url)
