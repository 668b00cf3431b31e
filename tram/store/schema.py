"""Creating and migrating the results database's schema (Alembic), safely across processes.

The schema version is an Alembic revision (tram/store/migrations/versions); `meta.schema_version`
mirrors it so that a tram of any age can tell which schema a file holds. Opening a database
brings an older schema forward (`tram db upgrade` does the same explicitly) and refuses a newer
or unknown one. Several processes may open one new database at once: creation and migration
run under a lock (a file lock beside an SQLite file, an advisory lock on PostgreSQL) and re-check
the revision inside it, so exactly one of them creates the tables.
"""

from __future__ import annotations

import contextlib
import fcntl
from collections.abc import Iterator
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect, text
from sqlalchemy.engine import Connection, Engine

from tram.errors import EmptyDatabase, StoreError

MIGRATIONS = Path(__file__).resolve().parent / "migrations"
#: Version-1 databases predate Alembic: they carry meta.schema_version = "1" only.
PRE_ALEMBIC = {"1": "0001"}


def alembic_config(connection: Connection | None = None) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.attributes["connection"] = connection
    return cfg


def known_revisions() -> list[str]:
    """Revisions from the first to the head, in order."""
    script = ScriptDirectory.from_config(alembic_config())
    return [s.revision for s in reversed(list(script.walk_revisions()))]


def head_revision() -> str:
    return known_revisions()[-1]


def schema_version_of(revision: str) -> str:
    """meta.schema_version of a revision: its number without leading zeros ("0002" -> "2")."""
    return str(int(revision))


@contextlib.contextmanager
def schema_lock(engine: Engine) -> Iterator[None]:
    """Serialise schema creation and migration between processes on one database."""
    db = engine.url.database
    if engine.dialect.name == "sqlite" and db and db != ":memory:":
        with open(f"{db}.schema-lock", "a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
    elif engine.dialect.name == "postgresql":
        with engine.connect() as conn:
            conn.execute(text("SELECT pg_advisory_lock(hashtext('tram-schema'))"))
            conn.commit()
            try:
                yield
            finally:
                conn.execute(text("SELECT pg_advisory_unlock(hashtext('tram-schema'))"))
                conn.commit()
    else:  # in-memory SQLite is private to its process; other dialects: no lock
        yield


def _creation_may_be_under_way(engine: Engine) -> bool:
    """Whether another process may be creating or migrating the database right now: for an
    SQLite file, only one that holds (or held) the lock file beside it."""
    db = engine.url.database
    if engine.dialect.name == "sqlite" and db and db != ":memory:":
        return Path(f"{db}.schema-lock").exists()
    return True


def database_revision(conn: Connection, url: str) -> str | None:
    """The schema revision a database holds; None for an empty database.

    Raises StoreError for a database that is not tram's or whose schema this tram does not know.
    """
    tables = set(inspect(conn).get_table_names())
    if not tables:
        return None
    if "meta" not in tables:
        raise StoreError(
            f"database {url} is not a tram database (no meta table)",
            "point --db / TRAM_DB at a tram database or a new file",
        )
    row = conn.execute(text("SELECT value FROM meta WHERE key = 'schema_version'")).first()
    found = row[0] if row else "unknown"
    revision = MigrationContext.configure(conn).get_current_revision()
    if revision is None:
        revision = PRE_ALEMBIC.get(found)
    known = known_revisions()
    newest = schema_version_of(known[-1])
    if revision is not None and revision not in known and not _newer(found, newest):
        # e.g. a branch's migration: the revision, not meta's number, says what it holds
        raise StoreError(
            f"database {url} has schema revision {revision!r}, which this tram does not know "
            f"(it reads revisions {known[0]} to {known[-1]})",
            "open it with the tram version whose migrations wrote it, or use a new --db file",
        )
    if revision not in known or found != schema_version_of(revision):
        raise StoreError(
            f"database {url} has schema version {found}, this tram reads versions 1 to {newest}",
            "use a new --db file, or the tram version that wrote it",
        )
    return revision


def _newer(found: str, newest: str) -> bool:
    return found.isdigit() and int(found) > int(newest)


def upgrade(
    engine: Engine, url: str, create: bool = True, artifact_root: str | None = None
) -> tuple[str | None, str]:
    """Bring the database to the head revision; returns (revision before, revision after).

    A database created here records `artifact_root` (an absolute path) as meta.artifact_root.
    A database that is not a local SQLite file must have one: its checkpoints cannot live
    "beside the file", and a relative root would depend on each command's working directory.
    """
    head = head_revision()
    try:  # a read-only look first: most opens need no lock (nor its file)
        with engine.connect() as conn:
            first = database_revision(conn, url)
    except StoreError:
        if not create and not _creation_may_be_under_way(engine):
            raise  # a reader leaves no lock file beside a database it refuses
        first = "unsettled"  # perhaps another process is creating or migrating it
    if first == head:
        return head, head
    if first is None and not create:
        raise EmptyDatabase(f"database {url} is empty", "run `tram sweep NAME` first")
    with schema_lock(engine), engine.connect() as conn:
        before = database_revision(conn, url)  # settled now: raises for a foreign database
        if before == head:
            return before, head
        if before is None and not create:
            raise EmptyDatabase(f"database {url} is empty", "run `tram sweep NAME` first")
        if before is None and artifact_root is None and engine.dialect.name != "sqlite":
            raise StoreError(
                f"a new {engine.dialect.name} database needs an absolute artifact root for "
                "its checkpoints",
                "set TRAM_ARTIFACTS=/shared/path (or pass --artifacts PATH) when creating it",
            )
        # SQLite alters a table by copying it; foreign keys would refuse dropping the old one.
        if engine.dialect.name == "sqlite":
            conn.exec_driver_sql("PRAGMA foreign_keys=OFF")
            conn.commit()
        cfg = alembic_config(conn)
        if before is not None and MigrationContext.configure(conn).get_current_revision() is None:
            command.stamp(cfg, before)  # a pre-Alembic database: record what it holds
        command.upgrade(cfg, "head")
        if before is None and artifact_root is not None:
            conn.execute(
                text("UPDATE meta SET value = :v WHERE key = 'artifact_root'"), {"v": artifact_root}
            )
        conn.commit()
        if engine.dialect.name == "sqlite":
            conn.exec_driver_sql("PRAGMA foreign_keys=ON")
            # persistent in the file: readers (reports) never block the sweep's writer
            conn.exec_driver_sql("PRAGMA journal_mode=WAL")
    return before, head
