"""Store paths beside the sweep's: `tram db upgrade` / `db current` (upgrade_database,
read_revision), which files count as an existing database, releases, dependents over many
runs, checkpoints a job needs, and whether a pid is alive."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys

import pytest
from store_rows import PROV, RUN_ROW

from tram.errors import StoreError
from tram.store import open_store
from tram.store.db import _pid_alive, database_exists, read_revision, upgrade_database
from tram.store.schema import known_revisions

ROW = RUN_ROW


def _key(i: int, tag: str = "k") -> str:
    return f"{tag}{i:0>63}"


def test_upgrade_database_creates_nested_folders_and_read_revision_reads_it(tmp_path):
    path = tmp_path / "a" / "b" / "t.db"
    url = f"sqlite:///{path}"
    head = known_revisions()[-1]
    assert upgrade_database(url) == (None, head)  # created, folders too
    assert upgrade_database(url) == (head, head)
    assert read_revision(url) == head
    con = sqlite3.connect(path)
    con.execute("update meta set value = '999' where key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(StoreError) as err:
        read_revision(url)
    assert err.value.problem.startswith(f"database {url} has schema version 999")


def test_which_files_count_as_an_existing_database(tmp_path):
    one = tmp_path / "one"
    one.write_bytes(b"x")  # not a database, but something to refuse rather than create over
    (tmp_path / "empty").write_bytes(b"")
    assert database_exists(f"sqlite:///{one}")
    assert not database_exists(f"sqlite:///{tmp_path / 'empty'}")
    assert not database_exists(f"sqlite:///{tmp_path / 'none'}")
    assert database_exists(f"sqlite:///{tmp_path}")  # a folder: opening it names the problem
    assert database_exists("sqlite:///:memory:")


def test_release_returns_only_the_given_running_jobs(store_url, sql):
    store = open_store(store_url)
    a, b, c = _key(1), _key(2), _key(3)
    store.add_sweep("e", "p", "sha", "c", [{**ROW, "key": k} for k in (a, b, c)])
    assert store.claim(a, "h:1:x", "h") and store.claim(b, "h:1:x", "h")
    assert store.claim(c, "h:1:x", "h")
    store.record_result(c, {"wall_time_s": 1.0, "summary": {}}, PROV, owner="h:1:x")
    store.release([a, c])  # c is done: it stays done
    assert dict(sql(store_url, "select key, status from runs")) == {
        a: "pending",
        b: "running",
        c: "done",
    }
    store.close()


def test_dependents_follow_every_chunk_of_a_wide_frontier(store_url):
    store = open_store(store_url)
    root = _key(0, "r")
    kids = [_key(i, "c") for i in range(501)]  # over one 500-key chunk
    grand = [_key(i, "g") for i in range(501)]
    rows = [{**ROW, "key": k} for k in [root, *kids, *grand]]
    deps = [(k, root, "weights") for k in kids] + [
        (g, k, "weights") for g, k in zip(grand, kids, strict=True)
    ]
    store.add_sweep("e", "p", "sha", "c", rows, deps=deps)
    assert store.dependents([root]) == sorted(kids + grand)
    store.add_sweep("e", "p", "sha", "c", rows, deps=deps)  # again: every key is known
    assert len(store.dependents([root])) == 1002
    store.close()


def test_missing_checkpoints_are_refused_naming_the_first_and_how_many_more(db_url):
    store = open_store(db_url)
    trains = [_key(i, "t") for i in range(3)]
    evals = [_key(i, "e") for i in range(3)]
    rows = [{**ROW, "kind": "train", "key": k} for k in trains]
    rows += [{**ROW, "key": k} for k in evals]
    deps = [(e, t, "weights") for e, t in zip(evals, trains, strict=True)]
    store.add_sweep("e", "p", "sha", "c", rows, deps=deps)
    store.artifact_root.mkdir(parents=True)  # the root is there, its files are not
    for t in trains:
        ck = [{"path": f"{t}.pt", "sha256": "f" * 64, "bytes": 1}]  # never written
        store.record_result(t, {"wall_time_s": 1.0, "summary": {}, "checkpoints": ck}, PROV)
    for n, more in ((1, ""), (2, " (and 1 more)"), (3, " (and 2 more)")):
        with pytest.raises(StoreError) as err:
            store.require_checkpoints(deps[:n], "e")
        assert err.value.problem.endswith(f"{store.checkpoint_file(trains[0])}{more}"), n
    store.close()


def test_pid_alive():
    assert _pid_alive(os.getpid())
    done = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True
    )
    assert not _pid_alive(int(done.stdout))  # exited and reaped


def test_a_pid_this_process_may_not_signal_is_alive(monkeypatch):
    import tram.store.db as db

    def kill(pid, sig):
        raise PermissionError(1, "Operation not permitted")  # another user's process

    monkeypatch.setattr(db.os, "kill", kill)
    assert _pid_alive(1)


def test_an_empty_file_is_an_empty_database_to_read(tmp_path):
    (tmp_path / "t.db").write_bytes(b"")
    url = f"sqlite:///{tmp_path / 't.db'}"
    with pytest.raises(StoreError) as err:
        open_store(url, create=False)
    assert (err.value.problem, err.value.fix) == (
        f"database {url} is empty",
        "run `tram sweep NAME` first",
    )
    assert (tmp_path / "t.db").read_bytes() == b""  # nothing written into it


def test_the_head_is_the_last_revision_however_many_there_are(monkeypatch):
    from tram.store import schema

    real = known_revisions()
    assert schema.head_revision() == real[-1]
    monkeypatch.setattr(schema, "known_revisions", lambda: [*real, "0777"])
    assert schema.head_revision() == "0777"
