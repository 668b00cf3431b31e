"""A PostgreSQL results database (issue 21, item 3): sweeps started together on one new server
database all succeed and run each job once; a dry run on an empty one prints the plan and
creates nothing; the migrations run there. The server is tests/pg_server.py's: where none can
be started these tests are skipped, saying why."""

import multiprocessing
import os
import random
import subprocess
import sys

import pytest
from cli_helpers import SCRIPTED_TOML, tram
from sqlalchemy import create_engine, text
from store_rows import RUN_ROW

from tram.errors import EmptyDatabase
from tram.store import SCHEMA_VERSION, open_store
from tram.store.db import read_revision, upgrade_database
from tram.store.schema import head_revision


@pytest.fixture(autouse=True)
def artifacts(tmp_path, monkeypatch):
    """Checkpoints of a server database live in a folder it names (no SQLite file to sit by)."""
    root = tmp_path / "artifacts"
    root.mkdir()
    monkeypatch.setenv("TRAM_ARTIFACTS", str(root))
    return root


def sweep_rows(n_train: int = 300):
    """A sweep's run rows and run_deps rows: trainings, and one evaluation of each: more runs
    than add_sweep inserts in one statement."""
    rows, deps = [], []
    for i in range(n_train):
        train, ev = f"t{i:063d}", f"e{i:063d}"
        rows.append({"key": train, **RUN_ROW, "kind": "train", "seed": i, "config": {"i": i}})
        rows.append({"key": ev, **RUN_ROW, "seed": i, "config": {"i": i}, "depends_on": train})
        deps.append((ev, train, "weights"))
    return rows, deps


def add_at_once(url, barrier, seed, skip_conflicts, results):
    """One process of the concurrent test: add the sweep (in its own order) when all are ready."""
    try:
        from tram.store import db

        if not skip_conflicts:  # as on a database whose INSERT has no ON CONFLICT: the retry
            db._CONFLICT_SKIPPING_INSERTS.pop("postgresql")
        store = db.open_store(url)
        rows, deps = sweep_rows()
        random.Random(seed).shuffle(rows)
        random.Random(seed).shuffle(deps)
        barrier.wait(timeout=120)
        store.add_sweep("e", "p", "sha", "abc", rows, deps=deps)
        store.close()
        results.put("ok")
    except BaseException as exc:  # reported to the test, which names it
        barrier.abort()  # the others stop waiting for this one
        results.put(f"{type(exc).__name__}: {str(exc)[:400]}")


@pytest.mark.parametrize(
    "backend", ["sqlite", "postgresql", "postgresql-retry"], ids=["sqlite", "pg", "pg-retry"]
)
def test_sweeps_adding_the_same_runs_at_once_all_succeed(backend, request, sql):
    """Three processes add one sweep's runs at the same moment, each in another order: none fails
    (no duplicate key, no deadlock), each run is in the table once, a known run is untouched
    and every sweep links all its runs. "pg-retry": without ON CONFLICT (other databases)."""
    url = request.getfixturevalue("db_url" if backend == "sqlite" else "pg_url")
    rows, deps = sweep_rows()
    store = open_store(url)  # a known run, already running: the new sweeps leave it as it is
    store.add_sweep(
        "e", "p", "sha", "abc", rows[:3], deps=[d for d in deps if d[0] == rows[1]["key"]]
    )
    assert store.claim(rows[0]["key"], "h:1:a", "h")
    store.close()
    n = 3
    ctx = multiprocessing.get_context("spawn")
    barrier, results = ctx.Barrier(n), ctx.Queue()
    procs = [
        ctx.Process(
            target=add_at_once, args=(url, barrier, i, backend != "postgresql-retry", results)
        )
        for i in range(n)
    ]
    for p in procs:
        p.start()
    outcomes = [results.get(timeout=180) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    assert outcomes == ["ok"] * n
    assert sql(url, "select count(*), count(distinct key) from runs") == [(len(rows), len(rows))]
    assert sql(
        url, "select status, attempts, count(*) from runs group by status, attempts order by status"
    ) == [("pending", 0, len(rows) - 1), ("running", 1, 1)]
    assert sql(url, "select count(*) from sweeps") == [(n + 1,)]
    assert sql(url, "select count(*) from sweep_runs") == [(n * len(rows) + 3,)]
    assert sql(url, "select run_key, dep_key, role from run_deps order by run_key") == sorted(deps)


def test_sweeps_started_together_on_a_new_database_run_each_job_once(tmp_path, pg_url, sql):
    """Three `tram sweep` processes on one new PostgreSQL database (issue 21: 1 of 2 and 2 of
    3 used to end in IntegrityError on runs_pkey): all exit 0, each job ran once."""
    seeds = list(range(4))
    exp = tmp_path / "experiments.toml"
    exp.write_text(SCRIPTED_TOML.format(eval_batch=50, episodes=50, seeds=seeds))
    cmd = [sys.executable, "-m", "tram.cli", "sweep", "e", "-e", exp, "--db", pg_url, "-w", "1"]
    procs = [
        subprocess.Popen(
            [str(c) for c in cmd],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
            env={**os.environ, "TRAM_TRACEBACK": "1"},  # a crash shows as itself
        )
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [o[-2000:] for o in outs]
    n_jobs = 3 * len(seeds)
    assert sql(pg_url, "select status, count(*) from runs group by status") == [("done", n_jobs)]
    assert sql(pg_url, "select max(attempts), min(attempts) from runs") == [(1, 1)]
    assert sql(pg_url, "select count(*) from episodes") == [(n_jobs * 50,)]
    assert sql(pg_url, "select count(*) from sweep_runs") == [(3 * n_jobs,)]


def _tables(url: str) -> list[str]:
    eng = create_engine(url)
    with eng.connect() as c:
        names = c.execute(
            text("select table_name from information_schema.tables where table_schema = 'public'")
        ).scalars()
        out = sorted(names)
    eng.dispose()
    return out


def test_dry_run_on_an_empty_server_database_prints_the_plan_and_creates_nothing(tmp_path, pg_url):
    exp = tmp_path / "experiments.toml"
    exp.write_text(SCRIPTED_TOML.format(eval_batch=50, episodes=8, seeds=[0, 1]))
    r = tram("sweep", "e", "-e", exp, "--db", pg_url, "--dry-run")
    assert r.exit_code == 0, r.output
    assert "6 jobs" in r.output and "yield" in r.output
    assert _tables(pg_url) == []
    # reading it is still refused, as before
    with pytest.raises(
        EmptyDatabase, match=r"database .* is empty \(run `tram sweep NAME` first\)"
    ):
        open_store(pg_url, create=False)
    assert _tables(pg_url) == []


def test_migrations_create_and_bring_a_server_database_forward(pg_url, sql):
    """A new database gets the head schema; a version-1 one (made by migration 0001) is brought
    forward with its rows, and reopening changes nothing."""
    store = open_store(pg_url)
    store.close()
    assert read_revision(pg_url) == head_revision()
    assert sql(pg_url, "select value from meta where key = 'schema_version'") == [(SCHEMA_VERSION,)]
    open_store(pg_url, create=False).close()
    assert upgrade_database(pg_url) == (head_revision(), head_revision())

    from alembic import command

    from tram.store import schema

    old = pg_url.rsplit("/", 1)[0] + "/tram_test_v1"
    with create_engine(pg_url).connect() as c:  # a second database on the same server
        c.execution_options(isolation_level="AUTOCOMMIT").exec_driver_sql(
            "CREATE DATABASE tram_test_v1"
        )
    eng = create_engine(old)
    with eng.connect() as conn:
        command.upgrade(schema.alembic_config(conn), "0001")
        conn.commit()
        run = (
            "INSERT INTO runs (key, kind, status, experiment, agent, agent_kind, scenario, seed, "
            "thresholds, config, depends_on, attempts) VALUES (:k, :kind, 'done', 'e', 'a', "
            "'dqn', 's', 0, '{}', '{}', :dep, 1)"
        )
        conn.execute(text(run), {"k": "t" * 64, "kind": "train", "dep": None})
        conn.execute(text(run), {"k": "e" * 64, "kind": "eval", "dep": "t" * 64})
        conn.execute(
            text(
                "INSERT INTO checkpoints (run_key, path, sha256, bytes, created_at) VALUES "
                "(:k, :p, 'x', 1, now())"
            ),
            {"k": "t" * 64, "p": f"/old/results/checkpoints/{'t' * 64}.pt"},
        )
        conn.commit()
    eng.dispose()
    assert read_revision(old) == "0001"
    open_store(old).close()  # opening migrates forward
    assert read_revision(old) == head_revision()
    assert sql(old, "select run_key, dep_key, role from run_deps") == [
        ("e" * 64, "t" * 64, "weights")
    ]
    assert sql(old, "select path from checkpoints") == [(f"{'t' * 64}.pt",)]
    assert sql(old, "select key, status from runs order by key") == [
        ("e" * 64, "done"),
        ("t" * 64, "done"),
    ]
    open_store(old, create=False).close()


# --- issue 21, item 1: the artifact root of a server database -----------------------------


def test_a_new_server_database_needs_an_absolute_artifact_root(tmp_path, pg_url, monkeypatch):
    monkeypatch.delenv("TRAM_ARTIFACTS")
    exp = tmp_path / "experiments.toml"
    exp.write_text(SCRIPTED_TOML.format(eval_batch=50, episodes=8, seeds=[0]))
    r = tram("sweep", "e", "-e", exp, "--db", pg_url, "--workers", "0")
    assert r.exit_code == 2, r.output
    line = r.output.strip()
    assert "\n" not in line and "needs an absolute artifact root" in line
    assert "TRAM_ARTIFACTS" in line and "--artifacts" in line
    assert _tables(pg_url) == []  # refused before anything was created


def test_a_server_databases_checkpoints_are_found_from_any_directory(
    tmp_path, pg_url, monkeypatch, artifacts, sql
):
    open_store(pg_url).close()  # created with TRAM_ARTIFACTS set (the autouse fixture)
    assert sql(pg_url, "select value from meta where key = 'artifact_root'") == [
        (str(artifacts.resolve()),)
    ]
    monkeypatch.delenv("TRAM_ARTIFACTS")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    store = open_store(pg_url, create=False)
    assert store.artifact_root == artifacts.resolve()
    assert store.missing_root() is None
    store.close()


def test_an_explicit_artifacts_option_is_recorded_at_creation(tmp_path, pg_url, monkeypatch, sql):
    monkeypatch.delenv("TRAM_ARTIFACTS")
    r = tram("db", "upgrade", "--db", pg_url, "--artifacts", tmp_path / "ck")
    assert r.exit_code == 0, r.output
    assert sql(pg_url, "select value from meta where key = 'artifact_root'") == [
        (str((tmp_path / "ck").resolve()),)
    ]


# --- issue 21, item 2: a lease's expiry is its owner's, on PostgreSQL too --------------------


def test_a_lease_keeps_its_owners_timeout_on_postgresql(pg_url):
    import time

    store = open_store(pg_url)
    (row,) = sweep_rows(1)[0][:1]
    store.add_sweep("e", "p", "sha", "abc", [row])
    assert store.claim(row["key"], "elsewhere:1:a", "elsewhere", lease_timeout_s=120)
    time.sleep(1.2)
    assert store.release_stale(host="here") == 0  # a 1-s observer does not steal it
    store.close()
    store = open_store(pg_url)
    store.release([row["key"]])
    assert store.claim(row["key"], "elsewhere:1:b", "elsewhere", lease_timeout_s=0.5)
    time.sleep(1.0)
    assert store.release_stale(host="here") == 1
    store.close()


def test_a_server_url_is_printed_without_its_password_and_a_refusal_is_one_line(pg_url):
    """Issue 22: a password in --db never reaches the terminal; psycopg's multi-line refusal
    (no server at that port) is one line, exit 2."""
    open_store(pg_url).close()
    with_pw = pg_url.replace("postgres@", "postgres:s3cret@")  # the server trusts: any password
    for args in (("runs",), ("db", "current"), ("db", "upgrade")):
        r = tram(*args, "--db", with_pw)
        assert r.exit_code == 0, r.output
        assert "s3cret" not in r.output and "postgres:***@" in " ".join(r.output.split())
    closed = with_pw.rsplit(":", 1)[0] + ":1/nothing"  # port 1: nothing listens there
    r = tram("runs", "--db", closed)
    assert r.exit_code == 2
    line = r.output.strip()
    assert (
        "\n" not in line and line.startswith("error: cannot open database") and "s3cret" not in line
    )
