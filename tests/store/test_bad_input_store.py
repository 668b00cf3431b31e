"""A new user's bad databases: one line naming the problem and the fix (exit 2), nothing written.

Not a database file, an unknown Alembic revision, a path where no database is yet (read-only
commands never create one, nor its folder), and the schema lock only where a schema is made.
"""

import sqlite3

import pytest
from cli_helpers import tram

from tests.conftest import ROOT
from tram.errors import StoreError
from tram.store import open_store
from tram.store.schema import known_revisions


@pytest.mark.parametrize(
    "args", [["runs"], ["sweep", "smoke", "--dry-run"], ["db", "current"], ["db", "upgrade"]]
)
def test_a_file_that_is_not_a_database_is_one_line_exit_2_untouched(tmp_path, args):
    path = tmp_path / "x.db"
    path.write_text("hi\n")
    extra = ["-e", ROOT / "experiments.toml"] if args[0] == "sweep" else []
    out = tram(*args, *extra, "--db", f"sqlite:///{path}")
    assert out.exit_code == 2, out.output
    line = out.output.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(f"error: sqlite:///{path} is not an SQLite database file")
    assert "point --db / TRAM_DB at a tram database" in line
    assert path.read_text() == "hi\n"


def test_an_unknown_revision_is_named_with_the_fix(tmp_path):
    path = tmp_path / "t.db"
    open_store(f"sqlite:///{path}").close()
    con = sqlite3.connect(path)
    con.execute("update alembic_version set version_num = 'deadbeef1234'")
    con.commit()
    con.close()
    before = path.read_bytes()
    with pytest.raises(StoreError) as err:
        open_store(f"sqlite:///{path}")
    known = known_revisions()
    assert err.value.problem == (
        f"database sqlite:///{path} has schema revision 'deadbeef1234', which this tram does "
        f"not know (it reads revisions {known[0]} to {known[-1]})"
    )
    assert "tram version whose migrations wrote it" in err.value.fix
    out = tram("db", "current", "--db", f"sqlite:///{path}")
    assert out.exit_code == 2 and "'deadbeef1234'" in out.output
    assert "has schema version 2" not in out.output  # the self-contradicting old message
    assert path.read_bytes() == before


@pytest.mark.parametrize("args", [["db", "current"], ["runs"], ["report", "--table", "3"]])
def test_read_only_commands_create_no_database_nor_folder(tmp_path, args):
    path = tmp_path / "new" / "y.db"
    out = tram(*args, "--db", f"sqlite:///{path}")
    assert out.exit_code == 2, out.output
    assert f"no database at {path}" in out.output and "tram sweep NAME" in out.output
    assert not (tmp_path / "new").exists()


def test_a_dry_run_plans_without_creating_the_database(tmp_path):
    exp = ROOT / "experiments.toml"
    path = tmp_path / "new" / "y.db"
    out = tram("sweep", "smoke", "--dry-run", "--db", f"sqlite:///{path}", "-e", exp)
    assert out.exit_code == 0, out.output
    assert "plan: experiment smoke" in out.output
    assert not (tmp_path / "new").exists()
    empty = tmp_path / "empty.db"
    empty.touch()  # an empty file: planned as new, and no connection writes a header into it
    out = tram("sweep", "smoke", "--dry-run", "--db", f"sqlite:///{empty}", "-e", exp)
    assert out.exit_code == 0, out.output
    assert empty.read_bytes() == b""
    assert tram("runs", "--db", f"sqlite:///{empty}").exit_code == 2
    assert empty.read_bytes() == b"" and not (tmp_path / "empty.db.schema-lock").exists()


def test_the_schema_lock_is_made_only_to_create_or_migrate(tmp_path):
    path = tmp_path / "t.db"
    lock = tmp_path / "t.db.schema-lock"
    open_store(f"sqlite:///{path}").close()
    assert lock.exists()  # creating the schema took the lock
    lock.unlink()
    open_store(f"sqlite:///{path}").close()  # at the head: a read-only look, no lock
    open_store(f"sqlite:///{path}", create=False).close()
    assert tram("db", "current", "--db", f"sqlite:///{path}").exit_code == 0
    assert not lock.exists()


@pytest.mark.parametrize("args", [["runs"], ["db", "current"], ["db", "upgrade"]])
def test_a_foreign_sqlite_file_is_refused_byte_identical(tmp_path, args):
    """No connection switches its journal mode (that writes the header): WAL is set once,
    when tram creates or migrates its own schema."""
    path = tmp_path / "other.db"
    con = sqlite3.connect(path)
    con.execute("create table stuff (x int)")
    con.commit()
    con.close()
    before = path.read_bytes()
    out = tram(*args, "--db", f"sqlite:///{path}")
    assert out.exit_code == 2 and "is not a tram database" in out.output
    assert path.read_bytes() == before


def test_a_new_database_is_in_wal_mode(tmp_path):
    path = tmp_path / "t.db"
    open_store(f"sqlite:///{path}").close()
    con = sqlite3.connect(path)
    try:
        assert con.execute("pragma journal_mode").fetchone() == ("wal",)
    finally:
        con.close()
