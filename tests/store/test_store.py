"""The results database: schema version guard, one-transaction results, stale-run release."""

import sqlite3

import pytest
from sqlalchemy import func, select
from store_rows import PROV, RUN_ROW

from tram.errors import StoreError
from tram.store import SCHEMA_VERSION, open_store
from tram.store.models import Episode, Meta, Run

ROW = {"key": "k" * 64, **RUN_ROW}
PROV = {**PROV, "packages": {"numpy": "2"}}


def result(n=3):
    return {
        "wall_time_s": 1.0,
        "summary": {"episodes": n},
        "episodes": {
            "seed": 7,
            "index": list(range(n)),
            "outcome": ["goal"] * n,
            "return": [1.0] * n,
            "steps": [5] * n,
            "time": [10.0] * n,
        },
        "metrics": [(0, "goal_rate", 0.5)],
    }


def test_new_database_gets_schema_version(db_url):
    store = open_store(db_url)
    with store.session() as s:
        assert s.get(Meta, "schema_version").value == SCHEMA_VERSION
    # WAL mode, so `tram report` can read while a sweep writes.
    with store.engine.connect() as c:
        assert c.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"


def test_other_schema_version_is_refused_and_left_intact(db_url, tmp_path):
    store = open_store(db_url)
    with store.sessions.begin() as s:
        s.get(Meta, "schema_version").value = "999"
    path = db_url.removeprefix("sqlite:///")
    before = open(path, "rb").read()
    with pytest.raises(StoreError, match="schema version 999"):
        open_store(db_url)
    assert open(path, "rb").read() == before


def test_foreign_database_is_refused(tmp_path):
    path = tmp_path / "other.db"
    con = sqlite3.connect(path)
    con.execute("create table stuff (x int)")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="not a tram database"):
        open_store(f"sqlite:///{path}")


def test_report_does_not_create_a_database(tmp_path):
    with pytest.raises(StoreError, match="no database at"):
        open_store(f"sqlite:///{tmp_path / 'none.db'}", create=False)


def test_record_result_is_idempotent_per_run(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "smoke", "sha", "abc", [ROW])
    store.add_sweep("e", "smoke", "sha", "abc", [ROW])  # a re-planned sweep adds no run
    assert store.claim(ROW["key"], "h:1:a", "h")
    store.record_result(ROW["key"], result(3), PROV)
    store.record_result(ROW["key"], result(2), PROV)  # a retry replaces, never duplicates
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(Run)) == 1
        assert s.scalar(select(func.count()).select_from(Episode)) == 2
        run = s.get(Run, ROW["key"])
        assert run.status == "done" and run.code_version == "abc" and run.attempts == 1


def test_failed_result_rolls_back_whole_job(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "smoke", "sha", "abc", [ROW])
    bad = result(3)
    bad["episodes"]["index"] = [0, 0, 1]  # duplicate episode index violates the unique index
    with pytest.raises(Exception):
        store.record_result(ROW["key"], bad, PROV)
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(Episode)) == 0
        assert s.get(Run, ROW["key"]).status == "pending"


def test_release_stale_running(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "smoke", "sha", "abc", [ROW])
    # A coordinator on this host whose process is gone: released at once.
    assert store.claim(ROW["key"], f"h:{2**22 + 12345}:a", "h", lease_timeout_s=3600)
    assert store.release_stale(host="h") == 1
    assert store.statuses([ROW["key"]]) == {ROW["key"]: "pending"}
