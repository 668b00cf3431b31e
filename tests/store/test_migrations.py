"""Schema migrations: a version-1 database comes forward intact; newer ones are refused."""

import hashlib
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import func, select

from tram.errors import StoreError
from tram.store import SCHEMA_VERSION, open_store
from tram.store.models import Checkpoint, Episode, Meta, Metric, Run, RunDependency

V1 = Path(__file__).parent / "data" / "v1"  # made by tram 0.1 (schema 1) from experiments.toml


def v1_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "results"
    shutil.copytree(V1, dst)
    return dst / "tram.db"


def rows(path: Path, sql: str) -> list:
    con = sqlite3.connect(path)
    try:
        return con.execute(sql).fetchall()
    finally:
        con.close()


def test_version_1_database_is_upgraded_with_every_row_intact(tmp_path):
    path = v1_copy(tmp_path)
    runs_before = rows(
        path, "select key, status, agent, seed, config, summary from runs order by key"
    )
    episodes_before = rows(
        path,
        'select run_key, "index", outcome, episode_return, time_s '
        'from episodes order by run_key, "index"',
    )
    metrics_before = rows(path, "select run_key, step, name, value from metrics order by id")
    ((ck_key, ck_sha),) = rows(path, "select run_key, sha256 from checkpoints")
    assert rows(path, "select value from meta where key = 'schema_version'") == [("1",)]

    store = open_store(f"sqlite:///{path}")  # opening migrates forward
    assert (
        rows(path, "select key, status, agent, seed, config, summary from runs order by key")
        == runs_before
    )
    assert (
        rows(
            path,
            'select run_key, "index", outcome, episode_return, time_s from episodes '
            'order by run_key, "index"',
        )
        == episodes_before
    )
    assert (
        rows(path, "select run_key, step, name, value from metrics order by id") == metrics_before
    )
    with store.session() as s:
        assert s.get(Meta, "schema_version").value == SCHEMA_VERSION
        # The evaluations' dependency on the trained run moved into the link table.
        deps = s.execute(
            select(RunDependency.run_key, RunDependency.dep_key, RunDependency.role)
        ).all()
        assert len(deps) == 2 and {d[1] for d in deps} == {ck_key}
        assert {d[2] for d in deps} == {"weights"}
        assert s.scalar(select(func.count()).select_from(Episode)) == len(episodes_before)
        assert s.scalar(select(func.count()).select_from(Metric)) == len(metrics_before)
        ck = s.scalars(select(Checkpoint)).one()
    # The checkpoint path became relative to the artifact root beside the database.
    assert ck.path == f"{ck_key}.pt"
    f = store.checkpoint_file(ck_key)
    assert f == path.parent / "checkpoints" / f"{ck_key}.pt"
    assert hashlib.sha256(f.read_bytes()).hexdigest() == ck_sha
    store.close()
    # Opening again changes nothing.
    before = path.read_bytes()
    open_store(f"sqlite:///{path}").close()
    assert path.read_bytes() == before


def test_upgraded_database_takes_new_runs(tmp_path):
    from typer.testing import CliRunner

    from tram.cli import app

    path = v1_copy(tmp_path)
    r = CliRunner().invoke(
        app,
        [
            "sweep",
            "e",
            "-e",
            str(V1 / "experiments.toml"),
            "--db",
            f"sqlite:///{path}",
            "--workers",
            "0",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "4 already done, 0 ran" in r.output  # same keys: nothing recomputed


def test_tram_db_upgrade_command(tmp_path):
    path = v1_copy(tmp_path)
    url = f"sqlite:///{path}"
    cmd = [sys.executable, "-m", "tram.cli", "db"]
    out = subprocess.run(cmd + ["current", "--db", url], capture_output=True, text=True)
    assert out.returncode == 0 and "schema version 1;" in out.stdout
    out = subprocess.run(cmd + ["upgrade", "--db", url], capture_output=True, text=True)
    assert (
        out.returncode == 0 and f"from version 1 to schema version {SCHEMA_VERSION}" in out.stdout
    )
    out = subprocess.run(cmd + ["upgrade", "--db", url], capture_output=True, text=True)
    assert out.returncode == 0 and "up to date" in out.stdout


def test_database_newer_than_the_code_is_refused_intact(tmp_path):
    path = tmp_path / "tram.db"
    open_store(f"sqlite:///{path}").close()
    con = sqlite3.connect(path)
    con.execute("update alembic_version set version_num = '9999'")
    con.execute("update meta set value = '9999' where key = 'schema_version'")
    con.commit()
    con.close()
    before = path.read_bytes()
    with pytest.raises(StoreError, match="schema version 9999.*tram version that wrote it"):
        open_store(f"sqlite:///{path}")
    assert path.read_bytes() == before


def test_new_database_records_artifact_root_and_head(tmp_path):
    store = open_store(f"sqlite:///{tmp_path / 'x' / 'tram.db'}")
    assert store.artifact_root == (tmp_path / "x" / "checkpoints").resolve()
    with store.session() as s:
        assert s.get(Meta, "artifact_root").value == "checkpoints"
        assert s.scalar(select(func.count()).select_from(Run)) == 0
    store.close()


def test_many_processes_create_one_new_database_at_once(tmp_path):
    """Schema creation is serialised: no 'table meta already exists' (issue 11, item 5)."""
    url = f"sqlite:///{tmp_path / 'new.db'}"
    code = (
        f"import sys; from tram.store import open_store; open_store({url!r}).close(); print('ok')"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for _ in range(6)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-400:] for o in outs]
    assert rows(tmp_path / "new.db", "select value from meta where key = 'schema_version'") == [
        (SCHEMA_VERSION,)
    ]


def test_version_2_running_jobs_keep_the_lease_they_had(tmp_path):
    """Revision 0003 gives a version-2 job running at the upgrade the expiry a version-2
    coordinator gave it (heartbeat + the 120-s default); other rows get none."""
    from alembic import command
    from sqlalchemy import create_engine

    from tram.store.schema import alembic_config

    path = tmp_path / "v2.db"
    engine = create_engine(f"sqlite:///{path}")
    with engine.connect() as conn:
        command.upgrade(alembic_config(conn), "0002")
        conn.commit()
    engine.dispose()
    con = sqlite3.connect(path)
    for key, status in (("a" * 64, "running"), ("b" * 64, "pending")):
        con.execute(
            "insert into runs (key, kind, status, experiment, agent, agent_kind, scenario, seed,"
            " thresholds, config, attempts, lease_owner, heartbeat_at) values"
            " (?, 'eval', ?, 'e', 'a', 'k', 's', 0, '{}', '{}', 1, 'h:1:x',"
            " '2026-01-02 03:04:05.000000')",
            (key, status),
        )
    con.commit()
    con.close()
    open_store(f"sqlite:///{path}").close()
    assert rows(path, "select key, lease_expires_at from runs order by key") == [
        ("a" * 64, "2026-01-02 03:06:05.000000"),
        ("b" * 64, None),
    ]
    assert rows(path, "select value from meta where key = 'schema_version'") == [("3",)]
