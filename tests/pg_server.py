"""A throwaway PostgreSQL server for the tests that need a server database.

`pg_server` (session scope) starts one server per test run from the distribution's binaries
(initdb, pg_ctl: on PATH or in /usr/lib/postgresql/*/bin) in a temp folder, listening on
127.0.0.1 only, on a free port, with fsync off; it is stopped (immediate mode) and its folder
removed when the session ends. `pg_url` gives each test a fresh empty database as a
postgresql+psycopg:// URL, and `store_url` runs a test once on each backend: an SQLite file
(conftest's `db_url`) and such a database, its checkpoints in the same folder either way
(`results/checkpoints` under the test's tmp_path). PostgreSQL refuses to run as root: run as
root, the server runs as the `postgres` system user. Where the binaries, that user or psycopg are missing, or the server
does not start, the tests that use it are skipped with the reason (TRAM_REQUIRE_PG=1 makes that
a failure instead, for a CI that has PostgreSQL).
"""

from __future__ import annotations

import contextlib
import glob
import importlib.util
import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

SERVER_SETTINGS = ["fsync=off", "synchronous_commit=off", "full_page_writes=off"]


def _bin_dir() -> Path | None:
    """The folder of initdb and pg_ctl: on PATH, else the newest /usr/lib/postgresql/N/bin."""
    found = shutil.which("initdb"), shutil.which("pg_ctl")
    if all(found):
        # pg_ctl finds `postgres` beside itself: use the real folder, not a symlink's
        return Path(found[1]).resolve().parent
    dirs = glob.glob("/usr/lib/postgresql/*/bin")
    dirs = [
        Path(d) for d in dirs if (Path(d) / "initdb").exists() and (Path(d) / "pg_ctl").exists()
    ]
    dirs.sort(key=lambda d: int(d.parent.name) if d.parent.name.isdigit() else 0)
    return dirs[-1] if dirs else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PgServer:
    """One running server: `new_database()` creates an empty database and returns its URL."""

    def __init__(self, bin_dir: Path, user: str | None):
        self.bin_dir = bin_dir
        self.user = user  # the system user the server runs as (None: this process's)
        self.folder = Path(tempfile.mkdtemp(prefix="tram-pg-"))
        self.data = self.folder / "data"
        self.log = self.folder / "server.log"
        self.port = 0
        self._numbers = itertools.count(1)
        if user is not None:
            pw = pwd.getpwnam(user)
            os.chown(self.folder, pw.pw_uid, pw.pw_gid)

    def _run(self, *args: str, timeout: float = 60) -> subprocess.CompletedProcess:
        return subprocess.run(
            [str(self.bin_dir / args[0]), *args[1:]],
            user=self.user,
            group=pwd.getpwnam(self.user).pw_gid if self.user else None,
            extra_groups=[] if self.user else None,
            cwd=self.folder,
            capture_output=True,
            text=True,
            timeout=timeout,
        )

    def start(self) -> None:
        r = self._run(
            "initdb", "-D", str(self.data), "-U", "postgres", "--auth=trust",
            "--no-locale", "--encoding=UTF8", "--no-sync",
        )  # fmt: skip
        if r.returncode != 0:
            raise RuntimeError(f"initdb failed: {(r.stderr or r.stdout).strip()[-500:]}")
        for _ in range(3):  # a free port may be taken before the server binds it
            self.port = _free_port()
            opts = [
                "-c listen_addresses=127.0.0.1",
                f"-c port={self.port}",
                f"-c unix_socket_directories={self.folder}",
                *(f"-c {s}" for s in SERVER_SETTINGS),
            ]
            r = self._run(
                "pg_ctl", "start", "-w", "-t", "60", "-D", str(self.data), "-l", str(self.log),
                "-o", " ".join(opts),
            )  # fmt: skip
            if r.returncode == 0:
                return
            if not self.log.exists() or "already in use" not in self.log.read_text():
                break
        log = self.log.read_text()[-800:] if self.log.exists() else ""
        raise RuntimeError(f"pg_ctl start failed: {(r.stderr or r.stdout).strip()} {log}")

    def stop(self) -> None:
        if (self.data / "postmaster.pid").exists():
            self._run("pg_ctl", "stop", "-m", "immediate", "-w", "-D", str(self.data))
        shutil.rmtree(self.folder, ignore_errors=True)

    def url(self, database: str) -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{database}"

    def new_database(self) -> str:
        import psycopg

        name = f"tram_test_{next(self._numbers)}"
        with psycopg.connect(
            host="127.0.0.1", port=self.port, user="postgres", dbname="postgres", autocommit=True
        ) as conn:
            conn.execute(f"CREATE DATABASE {name}")
        return self.url(name)


def missing() -> str | None:
    """Why no server can be started here; None when everything it needs is present."""
    if importlib.util.find_spec("psycopg") is None:
        return "psycopg is not installed (pip install 'psycopg[binary]>=3.1')"
    if _bin_dir() is None:
        return "no PostgreSQL server binaries (initdb, pg_ctl) on PATH or in /usr/lib/postgresql"
    if os.geteuid() == 0:
        try:
            pwd.getpwnam("postgres")
        except KeyError:
            return "running as root and there is no `postgres` system user to run the server as"
    return None


def _unavailable(reason: str):
    if os.environ.get("TRAM_REQUIRE_PG"):
        pytest.fail(f"TRAM_REQUIRE_PG is set but PostgreSQL is unavailable: {reason}")
    pytest.skip(f"PostgreSQL unavailable: {reason}")


@pytest.fixture(scope="session")
def pg_server():
    """A PostgreSQL server for this test run (skips the tests that use it if none can start)."""
    if reason := missing():
        _unavailable(reason)
    server = PgServer(_bin_dir(), "postgres" if os.geteuid() == 0 else None)
    try:
        server.start()
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        server.stop()
        _unavailable(f"the test server did not start: {exc}")
    try:
        yield server
    finally:
        with contextlib.suppress(Exception):
            server.stop()


@pytest.fixture
def pg_url(pg_server: PgServer) -> str:
    """A fresh empty database on the test server, as an SQLAlchemy URL."""
    return pg_server.new_database()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, tmp_path, monkeypatch) -> str:
    """The test's database on SQLite, then on PostgreSQL (skipped, saying why, where no server
    can start; a failure under TRAM_REQUIRE_PG=1). A server database records its artifact root
    from $TRAM_ARTIFACTS: the folder an SQLite file of `db_url` has beside it."""
    if request.param == "sqlite":
        return request.getfixturevalue("db_url")
    monkeypatch.setenv("TRAM_ARTIFACTS", str(tmp_path / "results" / "checkpoints"))
    return request.getfixturevalue("pg_url")
