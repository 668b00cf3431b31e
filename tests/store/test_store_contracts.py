"""The store's smaller promises by hand: each refusal names its problem and fix, episodes keep
the env kind's success flags and values, claims and retries, dependencies, and forget's files."""

from __future__ import annotations

import shutil
import sqlite3
import time
from datetime import UTC, datetime

import pytest
from store_rows import PROV, RUN_ROW

from tram.errors import StoreError
from tram.store import LeaseLost, open_store, schema
from tram.store.db import now
from tram.store.schema import known_revisions, schema_version_of

KEY, DEP = "k" * 64, "d" * 64
ROW = RUN_ROW


def _eps(success=None, values=None):
    eps = {
        "seed": 3,
        "index": [0, 1],
        "outcome": ["goal", "collision"],
        "return": [1.0, -1.0],
        "steps": [4, 2],
        "time": [8.0, 4.0],
    }
    if success is not None:
        eps["success"] = success
    if values is not None:
        eps["values"] = values
    return {"wall_time_s": 1.0, "summary": {}, "episodes": eps}


def test_refusals_name_the_problem_and_the_fix(tmp_path):
    with pytest.raises(StoreError) as err:
        open_store("nosuchdialect://x")
    assert err.value.problem.startswith("cannot use database URL 'nosuchdialect://x'")
    assert err.value.fix == "pass an SQLAlchemy URL such as sqlite:///results/tram.db"
    missing = f"sqlite:///{tmp_path / 'none.db'}"
    with pytest.raises(StoreError) as err:
        open_store(missing, create=False)
    assert (err.value.problem, err.value.fix) == (
        f"no database at {tmp_path / 'none.db'}",
        "run `tram sweep NAME` to create one there, or pass --db / TRAM_DB of an existing one",
    )
    with pytest.raises(StoreError) as err:
        open_store("sqlite:///:memory:", create=False)  # no file to look for: empty all the same
    assert (err.value.problem, err.value.fix) == (
        "database sqlite:///:memory: is empty",
        "run `tram sweep NAME` first",
    )
    other = tmp_path / "other.db"
    con = sqlite3.connect(other)
    con.execute("create table stuff (x int)")
    con.commit()
    con.close()
    with pytest.raises(StoreError) as err:
        open_store(f"sqlite:///{other}")
    assert err.value.fix == "point --db / TRAM_DB at a tram database or a new file"


def test_a_foreign_schema_version_names_the_versions_this_tram_reads(tmp_path):
    url = f"sqlite:///{tmp_path / 'a' / 'b' / 't.db'}"  # parent folders are created
    open_store(url).close()
    path = tmp_path / "a" / "b" / "t.db"
    con = sqlite3.connect(path)
    con.execute("update meta set value = '999' where key = 'schema_version'")
    con.commit()
    con.close()
    newest = schema_version_of(known_revisions()[-1])
    with pytest.raises(StoreError) as err:
        open_store(url)
    assert err.value.problem == (
        f"database {url} has schema version 999, this tram reads versions 1 to {newest}"
    )
    assert err.value.fix == "use a new --db file, or the tram version that wrote it"
    con = sqlite3.connect(path)
    con.execute("delete from meta where key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="has schema version unknown"):
        open_store(url)


def test_store_keeps_its_url_and_now_is_naive_utc(db_url):
    store = open_store(db_url)
    assert store.url == db_url
    t = now()
    assert t.tzinfo is None
    assert abs((datetime.now(UTC).replace(tzinfo=None) - t).total_seconds()) < 5
    store.close()


def test_episodes_keep_success_flags_and_values(db_url, sql):
    store = open_store(db_url)
    store.add_sweep("e", "p", "sha", "c", [{**ROW, "key": KEY}])
    assert sql(db_url, f"select attempts, status from runs where key = '{KEY}'") == [(0, "pending")]
    store.record_result(KEY, _eps(success=[True, False], values={"cv": [0.5, float("nan")]}), PROV)
    rows = sql(db_url, 'select `index`, success_time_s, "values" from episodes order by `index`')
    assert rows[0][1] == 8.0 and rows[1][1] is None  # the env kind's flags, not the labels
    assert rows[0][2] == '{"cv": 0.5}' and rows[1][2] == '{"cv": null}'  # NaN stored as NULL
    store.record_result(KEY, _eps(), PROV)  # no flags: no success time; no values: JSON null
    rows = sql(db_url, 'select success_time_s, "values" from episodes')
    assert [r[0] for r in rows] == [None, None] and all(r[1] in (None, "null") for r in rows)


def test_claims_retries_and_dependencies(store_url, sql):
    store = open_store(store_url)
    store.add_sweep(
        "e",
        "p",
        "sha",
        "c",
        [{**ROW, "key": DEP}, {**ROW, "key": KEY}],
        deps=[(KEY, DEP, "weights")],
    )
    assert store.dependencies(KEY) == {"weights": DEP} and store.dependencies(DEP) == {}
    assert store.claim(KEY, "h:1:a", "h")
    assert not store.claim(KEY, "h:2:b", "h")  # running: nobody else takes it
    started, attempts = sql(
        store_url, f"select started_at, attempts from runs where key = '{KEY}'"
    )[0]
    assert started is not None and attempts == 1
    store.record_failure(KEY, "boom", PROV, owner="h:1:a")
    assert not store.claim(KEY, "h:2:b", "h")  # a failed run waits for --retry-failed
    assert store.claim(KEY, "h:2:b", "h", retry_failed=True)
    assert sql(store_url, f"select attempts, lease_owner from runs where key = '{KEY}'") == [
        (2, "h:2:b")
    ]


def test_forget_returns_the_checkpoint_files_it_owned(store_url, sql):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "c", [{**ROW, "key": KEY}, {**ROW, "key": DEP}])
    res = {**_eps(), "checkpoints": [{"path": "checkpoints/k.pt", "sha256": "f" * 64, "bytes": 1}]}
    store.record_result(KEY, res, PROV)
    files = store.forget([KEY])
    assert files == [store.artifact_path("checkpoints/k.pt")] and files[0].is_absolute()
    assert sql(store_url, "select key from runs") == [(DEP,)]
    assert sql(store_url, "select count(*) from episodes") == [(0,)]


def test_now_is_utc_whatever_the_local_time_zone(monkeypatch):
    monkeypatch.setenv("TZ", "JST-9")  # POSIX form: no tz database needed
    time.tzset()
    try:
        local_offset = datetime.now() - datetime.now(UTC).replace(tzinfo=None)
        t = now()
        utc = datetime.now(UTC).replace(tzinfo=None)
    finally:
        monkeypatch.undo()
        time.tzset()
    assert round(local_offset.total_seconds() / 3600) == 9  # the zone did change
    assert abs((utc - t).total_seconds()) < 600  # hours apart if now() were local time


def test_retry_failed_claims_pending_runs_too(db_url):
    store = open_store(db_url)
    store.add_sweep("e", "p", "sha", "c", [{**ROW, "key": KEY}])
    assert store.claim(KEY, "h:1:a", "h", retry_failed=True)
    store.close()


def test_a_result_under_a_lost_lease_names_the_problem_and_the_fix(store_url, sql):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "c", [{**ROW, "key": KEY}])
    assert store.claim(KEY, "h:1:a", "h")
    with pytest.raises(LeaseLost) as err:
        store.record_result(KEY, _eps(), PROV, owner="h:2:b")
    assert (err.value.problem, err.value.fix) == (
        f"run {KEY[:12]} is no longer leased by this coordinator",
        "another sweep took it over after a missed heartbeat; it will record that run",
    )
    assert sql(store_url, "select count(*) from episodes") == [(0,)]  # nothing written
    store.close()


def test_a_path_that_cannot_be_opened_names_the_fix(tmp_path):
    with pytest.raises(StoreError) as err:
        open_store(f"sqlite:///{tmp_path}")  # a folder, not a database file
    assert err.value.problem == f"database path {tmp_path} is a folder"
    assert err.value.fix == "pass --db the path of a file"


def test_foreign_keys_hold_on_every_connection_after_creating_the_schema(tmp_path):
    """Creating or migrating the schema turns SQLite's foreign keys off on its connection
    (tables are altered by copying); that connection goes back to the pool with them on."""
    store = open_store(f"sqlite:///{tmp_path / 't.db'}")
    conns = [store.engine.connect() for _ in range(3)]  # the pooled ones and a fresh one
    try:
        assert [c.exec_driver_sql("PRAGMA foreign_keys").scalar() for c in conns] == [1, 1, 1]
    finally:
        for c in conns:
            c.close()
        store.close()


def test_close_folds_the_wal_into_the_database_file_while_others_read(tmp_path):
    """The last connection to close folds the WAL into the file by itself; close() does it
    also while another process keeps the database open, so the file alone is complete."""
    path = tmp_path / "t.db"
    store = open_store(f"sqlite:///{path}")
    reader = sqlite3.connect(path)
    try:
        assert reader.execute("select count(*) from runs").fetchall() == [(0,)]
        store.add_sweep("e", "p", "sha", "c", [{**ROW, "key": KEY}])
        store.close()
        shutil.copyfile(path, tmp_path / "copy.db")  # the database file without its -wal
    finally:
        reader.close()
    con = sqlite3.connect(tmp_path / "copy.db")
    try:
        assert con.execute("select key, status from runs").fetchall() == [(KEY, "pending")]
    finally:
        con.close()


def test_the_newest_version_named_in_a_refusal_is_the_last_revision(tmp_path, monkeypatch):
    """With more than two revisions the refusal still names the head's version."""
    url = f"sqlite:///{tmp_path / 't.db'}"
    open_store(url).close()
    con = sqlite3.connect(tmp_path / "t.db")
    con.execute("update meta set value = '999' where key = 'schema_version'")
    con.commit()
    con.close()
    real = known_revisions()
    monkeypatch.setattr(schema, "known_revisions", lambda: [*real, "0777"])
    with pytest.raises(StoreError) as err:
        open_store(url)
    assert err.value.problem.endswith("this tram reads versions 1 to 777")
