"""Opening the results database and the few transactions the coordinator needs.

SQLite is the embedded default (WAL mode so readers such as `tram report` never block the
sweep's writer, plus a busy timeout); any SQLAlchemy URL works. Only sweep coordinators
write. A coordinator claims a job atomically (pending -> running under its lease) and keeps the
lease alive by heartbeats, each of which sets the lease's expiry from the owner's own timeout;
only an expired lease is released, so two sweeps on one database never run the same job. Each
finished job's episodes, metrics, checkpoints and `done` status are committed in one
transaction, and only while the coordinator still holds the job's lease, so a killed sweep
never leaves half a result and a sweep whose lease was taken over replaces no file.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterable
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import bindparam, create_engine, delete, event, insert, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError, DatabaseError, IntegrityError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from tram.errors import EmptyDatabase, StoreError, TramError
from tram.store import schema
from tram.store.artifacts import remove_artifact, replace_artifact
from tram.store.faults import fault_error, one_line, shown_url
from tram.store.models import Checkpoint, Episode, Meta, Metric, Run, RunDependency, Sweep, SweepRun

DEFAULT_DB_PATH = Path("results") / "tram.db"
#: meta.schema_version this tram writes: the head migration's number.
SCHEMA_VERSION = schema.schema_version_of(schema.head_revision())
#: A job whose lease has not been refreshed for this long is taken to be orphaned.
DEFAULT_LEASE_TIMEOUT_S = 120.0


def default_url() -> str:
    return os.environ.get("TRAM_DB") or f"sqlite:///{DEFAULT_DB_PATH}"


def now() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


class LeaseLost(TramError):
    """A coordinator tried to record a job whose lease another coordinator has taken over."""


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    # No journal_mode here: setting it writes the file's header, and a file that is not
    # tram's must stay byte-identical. WAL is persistent: schema.upgrade sets it once.
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA busy_timeout=30000")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.close()


def sqlite_path(url: str) -> Path | None:
    """The file of an SQLite URL; None for other databases and in-memory SQLite."""
    if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
        return Path(url.removeprefix("sqlite:///"))
    return None


def no_database(url: str) -> StoreError | None:
    """The refusal for an SQLite file that does not exist (a server database is asked)."""
    path = sqlite_path(url)
    if path is None or path.exists():
        return None
    return StoreError(
        f"no database at {path}",
        "run `tram sweep NAME` to create one there, or pass --db / TRAM_DB of an existing one",
    )


def database_exists(url: str) -> bool:
    """False for an SQLite file that is missing or empty (nothing to read); True otherwise."""
    path = sqlite_path(url)
    return path is None or (path.exists() and (path.is_dir() or path.stat().st_size > 0))


def _engine(url: str, create: bool = False) -> Engine:
    """An engine on `url`; with `create`, the SQLite file's folder is made (connecting then
    creates the file): only commands that may create a database pass it."""
    path = sqlite_path(url)
    if create and path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # a file where a folder should be, no permission, ...
            raise StoreError(
                f"cannot create the folder {path.parent} of database {url}: {exc.strerror or exc}",
                "pass --db a path whose folder exists or can be created",
            ) from None
    if path is not None and path.is_dir():
        raise StoreError(f"database path {path} is a folder", "pass --db the path of a file")
    try:
        engine = create_engine(_read_only_url(url, path) if not create else url, future=True)
    except (ArgumentError, ImportError) as exc:
        raise StoreError(
            f"cannot use database URL {shown_url(url)!r}: {one_line(exc)}",
            "pass an SQLAlchemy URL such as sqlite:///results/tram.db",
        ) from None
    if engine.dialect.name == "sqlite":
        event.listen(engine, "connect", _sqlite_pragmas)
    return engine


def _read_only_url(url: str, path: Path | None) -> str:
    """For commands that only read: an SQLite file in a folder this user may not write is
    opened immutable, since a WAL database can otherwise not be read there (its -shm file
    cannot be made). Nobody can write a file there, so nothing changes under the reader."""
    if path is None or not path.exists() or os.access(path.parent, os.W_OK):
        return url
    return f"sqlite:///file:{path.resolve()}?mode=ro&immutable=1&uri=true"


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return None if math.isnan(value) else value  # NaN is stored as NULL; +-inf as they are


class Store:
    """A handle on one results database."""

    def __init__(self, engine: Engine, url: str):
        self.engine = engine
        self.url = shown_url(url)  # as messages print it: a password hidden (engine has it)
        self.sessions = sessionmaker(engine, expire_on_commit=False)

    # --- artifacts ------------------------------------------------------------------
    @property
    def recorded_artifact_root(self) -> str:
        """meta.artifact_root as the database holds it."""
        with self.sessions() as s:
            row = s.get(Meta, "artifact_root")
        return row.value if row else "checkpoints"

    @property
    def artifact_root(self) -> Path:
        """Where checkpoints live. A relative meta.artifact_root is relative to the SQLite
        file's folder (so a moved results folder keeps working); a server database records
        an absolute one; $TRAM_ARTIFACTS overrides it."""
        override = os.environ.get("TRAM_ARTIFACTS")
        if override:
            return Path(override).resolve()
        root = Path(self.recorded_artifact_root)
        if root.is_absolute():
            return root
        db = sqlite_path(self.url)
        base = (
            db.resolve().parent
            if db is not None
            else Path("results").resolve()  # a server database recorded relative: missing_root
        )
        return base / root

    def set_artifact_root(self, path: str | Path) -> Path:
        """Record an absolute artifact root (`tram db artifacts PATH`)."""
        root = Path(path).expanduser().resolve()
        with self.sessions.begin() as s:
            row = s.get(Meta, "artifact_root")
            if row is None:
                s.add(Meta(key="artifact_root", value=str(root)))
            else:
                row.value = str(root)
        return root

    def missing_root(self) -> StoreError | None:
        """The refusal for an artifact root that does not exist where it is looked for: its
        checkpoints are elsewhere (another working directory, an unmounted share), not lost,
        so the fix is to point tram at them, never to forget runs."""
        root = self.artifact_root
        if root.is_dir():
            return None
        how = (
            f"$TRAM_ARTIFACTS = {os.environ['TRAM_ARTIFACTS']}"
            if os.environ.get("TRAM_ARTIFACTS")
            else f"meta.artifact_root = {self.recorded_artifact_root!r}"
        )
        return StoreError(
            f"the artifact root of {self.url} is {root} ({how}), which does not exist here",
            "point tram at the folder that holds its checkpoints: set TRAM_ARTIFACTS=PATH, or "
            "record it once with `tram db artifacts PATH`",
        )

    def artifact_path(self, relative: str) -> Path:
        return self.artifact_root / relative

    # --- sweeps and planning -----------------------------------------------------------
    def add_sweep(
        self,
        name: str,
        profile: str,
        experiments_sha256: str,
        code_version: str,
        run_rows: list[dict[str, Any]],
        deps: Iterable[tuple[str, str, str]] = (),
    ) -> int:
        """Record a sweep and insert its runs as pending where they are not yet known.

        `deps` are (run_key, dep_key, role) rows of the run_deps link table. A known run is
        left as it is (its dependencies are part of its key, so its run_deps rows are these).
        Sweeps may add the same runs at once: a run another sweep inserts meanwhile is skipped,
        never an error, so each run is inserted once.
        """
        runs: dict[str, dict[str, Any]] = {}
        for row in run_rows:
            runs.setdefault(row["key"], {**row, "status": "pending", "attempts": 0})
        links: dict[tuple[str, str], dict[str, str]] = {}
        for run_key, dep_key, role in deps:
            links.setdefault(
                (run_key, dep_key), {"run_key": run_key, "dep_key": dep_key, "role": role}
            )
        # Every sweep inserts in key order: concurrent inserts of one key wait for each other
        # (ON CONFLICT DO NOTHING waits for the other transaction), they never deadlock.
        keys = sorted(runs)
        tries = 0
        while True:
            tries += 1
            try:
                with self.sessions.begin() as s:
                    sweep = Sweep(
                        name=name,
                        profile=profile,
                        experiments_sha256=experiments_sha256,
                        created_at=now(),
                        code_version=code_version,
                    )
                    s.add(sweep)
                    s.flush()
                    _insert_new(s, Run, [runs[k] for k in keys])
                    for chunk in _chunks(keys, 500):
                        s.execute(
                            insert(SweepRun), [{"sweep_id": sweep.id, "run_key": k} for k in chunk]
                        )
                    _insert_new(s, RunDependency, [links[k] for k in sorted(links)])
                    return sweep.id
            except IntegrityError:
                # Only where inserts cannot skip conflicts: another sweep inserted one of these
                # runs between _insert_new's look and its insert; the next try sees it.
                skipping = self.engine.dialect.name in _CONFLICT_SKIPPING_INSERTS
                if skipping or tries == _ADD_SWEEP_TRIES:
                    raise

    def statuses(self, keys: Iterable[str]) -> dict[str, str]:
        out: dict[str, str] = {}
        with self.sessions() as s:
            for chunk in _chunks(list(keys), 500):
                out.update(s.execute(select(Run.key, Run.status).where(Run.key.in_(chunk))).all())
        return out

    # --- leases -----------------------------------------------------------------------
    def claim(
        self,
        key: str,
        owner: str,
        host: str,
        retry_failed: bool = False,
        lease_timeout_s: float = DEFAULT_LEASE_TIMEOUT_S,
    ) -> bool:
        """Take a job atomically: True only if it was pending (or failed, when retrying) and
        is now running under `owner`'s lease, which expires `lease_timeout_s` after each of
        the owner's heartbeats."""
        claimable = ("pending", "failed") if retry_failed else ("pending",)
        with self.sessions.begin() as s:
            res = s.execute(
                update(Run)
                .where(Run.key == key, Run.status.in_(claimable))
                .values(_claimed(owner, host, lease_timeout_s))
            )
            return res.rowcount == 1

    def claim_many(
        self,
        keys: Iterable[str],
        owner: str,
        host: str,
        retry_failed: bool = False,
        lease_timeout_s: float = DEFAULT_LEASE_TIMEOUT_S,
    ) -> set[str]:
        """`claim` for several jobs in one transaction: the keys now running under `owner`'s
        lease. Each row goes from claimable to running in one UPDATE whose WHERE re-checks
        its status, as `claim`'s does, so a job is claimed by one coordinator only. On
        PostgreSQL the rows are locked first with SKIP LOCKED: a row another coordinator is
        claiming meanwhile is left to it (never waited on, so two batch claims cannot
        deadlock). Without UPDATE ... RETURNING (other databases), one `claim` per key."""
        keys = sorted(set(keys))
        if not keys:
            return set()
        if not self.engine.dialect.update_returning:
            return {k for k in keys if self.claim(k, owner, host, retry_failed, lease_timeout_s)}
        claimable = ("pending", "failed") if retry_failed else ("pending",)
        values = _claimed(owner, host, lease_timeout_s)
        got: set[str] = set()
        runs = Run.__table__
        # SQLite would walk the status index (every pending run) rather than look up the keys:
        # `status || ''` is no indexed column, so the primary key is used.
        status = Run.status + "" if self.engine.dialect.name == "sqlite" else Run.status
        with self.engine.begin() as c:
            for chunk in _chunks(keys, 500):
                which = Run.key.in_(chunk)
                if self.engine.dialect.name == "postgresql":
                    free = runs.alias("free")
                    which = Run.key.in_(
                        select(free.c.key)
                        .where(free.c.key.in_(chunk), free.c.status.in_(claimable))
                        .with_for_update(skip_locked=True)
                    )
                got.update(
                    c.scalars(
                        update(Run)
                        .where(which, status.in_(claimable))
                        .values(values)
                        .returning(Run.key)
                    )
                )
        return got

    def heartbeat(self, owner: str, lease_timeout_s: float = DEFAULT_LEASE_TIMEOUT_S) -> int:
        """Refresh every lease `owner` holds for another `lease_timeout_s`; returns how many."""
        t = now()
        with self.sessions.begin() as s:
            return s.execute(
                update(Run)
                .where(Run.lease_owner == owner, Run.status == "running")
                .values(heartbeat_at=t, lease_expires_at=t + timedelta(seconds=lease_timeout_s))
            ).rowcount

    def release_stale(self, host: str | None = None) -> int:
        """Jobs whose lease has expired go back to pending.

        The expiry belongs to the lease: its owner set it from its own lease timeout, so a
        coordinator with a short timeout never takes over a live lease of one with a long
        timeout. With `host`, leases of coordinators on that host whose process is gone are
        released at once (lease owners are "host:pid:nonce"): a sweep rerun after kill -9
        need not wait.
        """
        with self.sessions.begin() as s:
            stale = Run.lease_expires_at.is_(None) | (Run.lease_expires_at < now())
            if host is not None:
                owners = s.scalars(
                    select(Run.lease_owner)
                    .distinct()
                    .where(
                        Run.status == "running",
                        Run.lease_owner.startswith(f"{host}:", autoescape=True),
                    )
                ).all()
                dead = [o for o in owners if _on_host_and_gone(o, host)]
                stale = stale | Run.lease_owner.in_(dead)
            return s.execute(
                update(Run)
                .where(Run.status == "running", stale)
                .values(status="pending", lease_owner=None, lease_expires_at=None)
            ).rowcount

    def release(self, keys: Iterable[str], owner: str | None = None) -> None:
        """Jobs this coordinator holds but did not finish go back to pending."""
        with self.sessions.begin() as s:
            for chunk in _chunks(list(keys), 500):
                q = update(Run).where(Run.key.in_(chunk), Run.status == "running")
                if owner is not None:
                    q = q.where(Run.lease_owner == owner)
                s.execute(q.values(status="pending", lease_owner=None, lease_expires_at=None))

    def _finish(self, s: Session, key: str, owner: str | None, values: dict[str, Any]) -> None:
        q = update(Run).where(Run.key == key)
        if owner is not None:
            q = q.where(Run.lease_owner == owner, Run.status == "running")
        done = q.values(lease_owner=None, lease_expires_at=None, ended_at=now(), **values)
        if s.execute(done).rowcount != 1:
            raise LeaseLost(
                f"run {key[:12]} is no longer leased by this coordinator",
                "another sweep took it over after a missed heartbeat; it will record that run",
            )

    def record_failure(
        self, key: str, error: str, provenance: dict[str, Any], owner: str | None = None
    ) -> None:
        with self.sessions.begin() as s:
            self._finish(s, key, owner, {"status": "failed", "error": error, **provenance})

    def record_result(
        self, key: str, result: dict[str, Any], provenance: dict[str, Any], owner: str | None = None
    ) -> None:
        """Commit a job's episodes, metrics, checkpoint and done status in one transaction.

        With `owner`, the job must still be running under that lease, or nothing is written
        (LeaseLost). An attempt's staged checkpoint (`staged`: a file or a directory) is moved
        to its recorded path, replacing what is there, inside that transaction, after the lease
        check, which is the transaction's last statement: the row lock it takes keeps any other
        owner from recording (or moving its file) until this one commits. Staged checkpoints
        that are not moved are removed.
        """
        checkpoints = result.get("checkpoints", [])
        try:
            with self.sessions.begin() as s:
                # A retried job replaces whatever a failed attempt may have left.
                for model in (Episode, Metric, Checkpoint):
                    s.query(model).filter(model.run_key == key).delete()
                eps = result.get("episodes")
                if eps is not None:
                    s.bulk_insert_mappings(Episode, list(_episode_rows(key, eps)))
                s.bulk_insert_mappings(
                    Metric,
                    [
                        {"run_key": key, "step": int(st), "name": n, "value": _finite_or_none(v)}
                        for st, n, v in result.get("metrics", [])
                    ],
                )
                for ck in checkpoints:
                    s.add(
                        Checkpoint(
                            run_key=key,
                            path=ck["path"],
                            sha256=ck["sha256"],
                            bytes=ck["bytes"],
                            created_at=now(),
                        )
                    )
                self._finish(
                    s,
                    key,
                    owner,
                    {
                        "status": "done",
                        "error": None,
                        "wall_time_s": result.get("wall_time_s"),
                        "summary": result.get("summary"),
                        **provenance,
                    },
                )
                s.flush()  # the database's refusals come now, before any file moves
                for ck in checkpoints:
                    if ck.get("staged"):
                        replace_artifact(
                            self.artifact_path(ck["staged"]), self.artifact_path(ck["path"])
                        )
        finally:
            for ck in checkpoints:
                if ck.get("staged"):
                    remove_artifact(self.artifact_path(ck["staged"]))

    def record_results(
        self,
        items: list[tuple[str, dict[str, Any], dict[str, Any]]],
        owner: str | None = None,
    ) -> None:
        """`record_result` for several jobs, (key, result, provenance) each, in one
        transaction: a few statements for all of them instead of a transaction per job.

        All or nothing: each job's episodes, metrics, checkpoint rows and `done` status commit
        together, since the whole batch does. Any failure (a value the database refuses, a
        lease lost by any of them: LeaseLost) rolls back every job of the batch and raises;
        the caller then records each alone with `record_result`, so that a failure fails only
        the job that causes it. Results with staged checkpoint files are refused (ValueError):
        their files move inside their own transaction, by `record_result`.
        """
        if not items:
            return
        if any(ck.get("staged") for _, r, _ in items for ck in r.get("checkpoints", [])):
            raise ValueError("a result with staged checkpoints is recorded by record_result")
        keys = [k for k, _, _ in items]
        if len(set(keys)) != len(keys):
            raise ValueError("a batch records each run once")
        prov_columns = tuple(items[0][2])  # what record_result would set: the same columns
        if any(tuple(p) != prov_columns for _, _, p in items):
            raise ValueError("a batch's provenances name the same columns")
        t = now()
        episodes = [
            row
            for k, r, _ in items
            if r.get("episodes") is not None
            for row in _episode_rows(k, r["episodes"])
        ]
        metrics = [
            {"run_key": k, "step": int(st), "name": n, "value": _finite_or_none(v)}
            for k, r, _ in items
            for st, n, v in r.get("metrics", [])
        ]
        checkpoints = [
            {"run_key": k, "path": ck["path"], "sha256": ck["sha256"], "bytes": ck["bytes"]}
            | {"created_at": t}
            for k, r, _ in items
            for ck in r.get("checkpoints", [])
        ]
        finish = update(Run).where(Run.key == bindparam("b_key"))
        if owner is not None:
            finish = finish.where(Run.lease_owner == owner, Run.status == "running")
        finish = finish.values(
            status="done",
            error=None,
            lease_owner=None,
            lease_expires_at=None,
            ended_at=t,
            **{c: bindparam(f"b_{c}") for c in ("wall_time_s", "summary", *prov_columns)},
        )
        rows = [
            {
                "b_key": k,
                "b_wall_time_s": r.get("wall_time_s"),
                "b_summary": r.get("summary"),
                **{f"b_{c}": p[c] for c in prov_columns},
            }
            for k, r, p in items
        ]
        with self.engine.begin() as c:
            for chunk in _chunks(keys, 500):  # a retried job replaces what an attempt left
                for model in (Episode, Metric, Checkpoint):
                    c.execute(delete(model).where(model.run_key.in_(chunk)))
            for model, values in (
                (Episode, episodes),
                (Metric, metrics),
                (Checkpoint, checkpoints),
            ):
                for chunk in _chunks(values, 5000):
                    c.execute(insert(model), chunk)
            held = c.execute(finish, rows).rowcount
            if held != len(items):  # some lease was taken over: nothing of the batch is kept
                raise LeaseLost(
                    f"{len(items) - held} of {len(items)} runs are no longer leased by this "
                    "coordinator",
                    "record them one by one: those others took over are theirs to record",
                )

    def dependents(self, keys: Iterable[str]) -> list[str]:
        """Runs that depend on any of `keys`, directly or through others (run_deps), in key
        order, `keys` themselves excluded: an evaluation of forgotten weights must go too."""
        seen = set(keys)
        frontier = list(seen)
        found: set[str] = set()
        with self.sessions() as s:
            while frontier:
                nxt: list[str] = []
                for chunk in _chunks(frontier, 500):
                    nxt += s.scalars(
                        select(RunDependency.run_key).where(RunDependency.dep_key.in_(chunk))
                    )
                frontier = [k for k in dict.fromkeys(nxt) if k not in seen]
                seen.update(frontier)
                found.update(frontier)
        return sorted(found)

    def forget(self, keys: list[str]) -> list[Path]:
        """Delete runs with their episodes, metrics and checkpoint rows, in one transaction.

        Returns the checkpoints the runs owned, files or directories (the caller removes them
        with `tram.store.artifacts.remove_artifact`). The next sweep
        that plans these runs computes them again: the way to redo work after a code fix.
        """
        files: list[str] = []
        with self.sessions.begin() as s:
            for chunk in _chunks(keys, 500):
                files += list(
                    s.scalars(select(Checkpoint.path).where(Checkpoint.run_key.in_(chunk)))
                )
                for model in (Episode, Metric, Checkpoint, SweepRun):
                    s.query(model).filter(model.run_key.in_(chunk)).delete(
                        synchronize_session=False
                    )
                s.query(RunDependency).filter(
                    RunDependency.run_key.in_(chunk) | RunDependency.dep_key.in_(chunk)
                ).delete(synchronize_session=False)
                s.query(Run).filter(Run.key.in_(chunk)).delete(synchronize_session=False)
        return [self.artifact_path(f) for f in files]

    # --- reading --------------------------------------------------------------------
    def session(self) -> Session:
        return self.sessions()

    def dependencies(self, key: str) -> dict[str, str]:
        """role -> dep_key of a run."""
        with self.sessions() as s:
            return dict(
                s.execute(
                    select(RunDependency.role, RunDependency.dep_key).where(
                        RunDependency.run_key == key
                    )
                ).all()
            )

    def checkpoint_of(self, key: str) -> Checkpoint | None:
        with self.sessions() as s:
            return s.scalars(
                select(Checkpoint).where(Checkpoint.run_key == key).order_by(Checkpoint.id.desc())
            ).first()

    def checkpoints_of(self, keys: Iterable[str]) -> dict[str, Checkpoint]:
        """`checkpoint_of` of several runs in one read: key -> its latest checkpoint (runs that
        recorded none are left out)."""
        out: dict[str, Checkpoint] = {}
        with self.sessions() as s:
            for chunk in _chunks(sorted(set(keys)), 500):
                q = select(Checkpoint).where(Checkpoint.run_key.in_(chunk)).order_by(Checkpoint.id)
                out.update((ck.run_key, ck) for ck in s.scalars(q))  # the last id wins
        return out

    def checkpoint_file(self, key: str) -> Path | None:
        """The absolute path of a run's latest checkpoint, or None if it recorded none."""
        ck = self.checkpoint_of(key)
        return self.artifact_path(ck.path) if ck else None

    def require_checkpoints(self, deps: Iterable[tuple[str, str, str]], experiment: str) -> None:
        """Refuse, before any job is claimed, to run a job whose dependency is a done run whose
        recorded checkpoint file is gone: the job could only fail (and be recorded so).

        `deps` are (run_key, dep_key, role) rows, as for add_sweep; done runs are not rerun.
        """
        deps = list(deps)
        done = {k for k, st in self.statuses({r for r, _, _ in deps}).items() if st == "done"}
        needed = sorted({d for r, d, _ in deps if r not in done})
        dep_done = {k for k, st in self.statuses(needed).items() if st == "done"}
        gone = [(k, f) for k in needed if k in dep_done and (f := self.checkpoint_file(k))]
        gone = [(k, f) for k, f in gone if not f.exists()]
        if not gone:
            return
        if problem := self.missing_root():  # the files are elsewhere, not lost
            raise problem
        key, path = gone[0]
        with self.sessions() as s:
            run = s.get(Run, key)
        more = f" (and {len(gone) - 1} more)" if len(gone) > 1 else ""
        raise StoreError(
            f"checkpoint of {run.kind} run {key[:12]} ({run.agent} / {run.scenario} seed "
            f"{run.seed}) is missing: {path}{more}",
            f"restore it, or `tram forget --key {key[:12]} --yes` (its evaluations go with it) "
            f"then `tram sweep {experiment}` retrains it",
        )

    def close(self) -> None:
        """Settle the file on disk (fold the WAL into the database) and close connections."""
        if self.engine.dialect.name == "sqlite":
            with contextlib.suppress(OperationalError), self.engine.connect() as c:
                c.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")  # never waits on readers
        self.engine.dispose()


def _episode_rows(key: str, eps: dict[str, Any]):
    values = eps.get("values") or {}
    names = sorted(values)
    # Which outcomes are successes is the env kind's to say; a result without the flags
    # records no success time.
    success = eps.get("success") or [False] * len(eps["outcome"])
    for j, (i, o, r, n, t) in enumerate(
        zip(eps["index"], eps["outcome"], eps["return"], eps["steps"], eps["time"])
    ):
        yield {
            "run_key": key,
            "index": int(i),
            "seed": int(eps["seed"]),
            "outcome": o,
            "episode_return": float(r),
            "steps": int(n),
            "time_s": float(t),
            "success_time_s": float(t) if success[j] else None,
            "values": {v: _finite_or_none(values[v][j]) for v in names} or None,
        }


def _on_host_and_gone(owner: str, host: str) -> bool:
    """Whether lease owner "host:pid:nonce" ran on `host` (exactly: a host name may hold a
    colon) and its process is gone."""
    parts = owner.rsplit(":", 2)
    if len(parts) != 3 or parts[0] != host or not parts[1].isdigit():
        return False
    return not _pid_alive(int(parts[1]))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _chunks(items: list, n: int):
    for i in range(0, len(items), n):
        yield items[i : i + n]


#: INSERTs that skip a row whose primary key is taken (ON CONFLICT DO NOTHING), by dialect.
_CONFLICT_SKIPPING_INSERTS = {"postgresql": postgresql.insert, "sqlite": sqlite.insert}
#: add_sweep's transactions on a database without them, before a key conflict is an error.
_ADD_SWEEP_TRIES = 5


def _insert_new(s: Session, model: type, rows: list[dict[str, Any]]) -> None:
    """Insert the rows whose primary key the table does not hold, 500 at a time.

    PostgreSQL and SQLite skip a row that is there or that another transaction inserts
    meanwhile. Other databases leave out the rows found by a look first; a row inserted
    between the look and the insert is a key conflict (add_sweep tries again).
    """
    dialect = s.get_bind().dialect.name
    pk = list(model.__table__.primary_key.columns)
    for chunk in _chunks(rows, 500):
        if dialect in _CONFLICT_SKIPPING_INSERTS:
            s.execute(_CONFLICT_SKIPPING_INSERTS[dialect](model).on_conflict_do_nothing(), chunk)
            continue
        look = select(*pk).where(pk[0].in_({r[pk[0].key] for r in chunk}))
        found = set(s.execute(look).tuples())
        fresh = [r for r in chunk if tuple(r[c.key] for c in pk) not in found]
        if fresh:
            s.execute(insert(model), fresh)


def creation_artifact_root(url: str, artifacts: str | Path | None) -> str | None:
    """The absolute artifact root a database created now records: `artifacts` (--artifacts),
    else for a server database $TRAM_ARTIFACTS; None keeps an SQLite file's `checkpoints`
    beside it."""
    if artifacts is None and not url.startswith("sqlite"):
        artifacts = os.environ.get("TRAM_ARTIFACTS") or None
    return str(Path(artifacts).expanduser().resolve()) if artifacts is not None else None


def open_store(
    url: str | None = None, create: bool = True, artifacts: str | Path | None = None
) -> Store:
    """Open a results database, creating it or migrating an older schema forward.

    With create=False an empty or missing database is an error (reports never create one).
    A database of an unknown or newer schema is refused and left untouched. A database created
    here records `artifacts` as its artifact root (`creation_artifact_root`).
    """
    url = url or default_url()
    if not create and not database_exists(url):  # and no connection writes a header into it
        raise no_database(url) or EmptyDatabase(
            f"database {url} is empty", "run `tram sweep NAME` first"
        )
    engine = _engine(url, create=create)
    try:
        schema.upgrade(
            engine,
            shown_url(url),
            create=create,
            artifact_root=creation_artifact_root(url, artifacts),
        )
    except DatabaseError as exc:
        engine.dispose()
        raise _unopenable(url, exc) from None
    except StoreError:
        engine.dispose()
        raise
    return Store(engine, url)


def _unopenable(url: str, exc: DatabaseError) -> StoreError:
    if (fault := fault_error(exc, url)) is not None:  # read-only, disk full, ...
        return fault
    url = shown_url(url)
    if not isinstance(exc, OperationalError) and "not a database" in str(exc.orig):
        return StoreError(
            f"{url} is not an SQLite database file ({one_line(exc.orig)})",
            "point --db / TRAM_DB at a tram database or a path where none exists yet",
        )
    return StoreError(
        f"cannot open database {url}: {one_line(exc.orig)}",
        "check the path or URL passed with --db / TRAM_DB",
    )


def read_revision(url: str | None = None) -> str | None:
    """The schema revision of an existing database, read without writing anything (None:
    empty). `tram db current`."""
    url = url or default_url()
    if missing := no_database(url):
        raise missing
    engine = _engine(url)
    try:
        with engine.connect() as conn:
            return schema.database_revision(conn, shown_url(url))
    except DatabaseError as exc:
        raise _unopenable(url, exc) from None
    finally:
        engine.dispose()


def upgrade_database(
    url: str | None = None, artifacts: str | Path | None = None
) -> tuple[str | None, str]:
    """Create or migrate the database to the head revision (`tram db upgrade`)."""
    url = url or default_url()
    engine = _engine(url, create=True)
    try:
        return schema.upgrade(
            engine,
            shown_url(url),
            create=True,
            artifact_root=creation_artifact_root(url, artifacts),
        )
    except DatabaseError as exc:
        raise _unopenable(url, exc) from None
    finally:
        engine.dispose()


def _claimed(owner: str, host: str, lease_timeout_s: float) -> dict[str, Any]:
    """The columns a claim sets: running under `owner`'s lease from now, one attempt more."""
    t = now()
    return {
        "status": "running",
        "lease_owner": owner,
        "heartbeat_at": t,
        "lease_expires_at": t + timedelta(seconds=lease_timeout_s),
        "host": host,
        "started_at": t,
        "attempts": Run.attempts + 1,
    }
