"""A job's result is one transaction: a failure anywhere after the first episode insert (the
metric or checkpoint inserts, the status update, the commit itself) leaves nothing of it.

The failure is injected at the database connection (SQLAlchemy engine events), so the test
holds whatever statements `Store.record_result` issues and however it groups them.
"""

from __future__ import annotations

import pytest
from sqlalchemy import event
from store_rows import PROV, RUN_ROW

from tram.store import open_store

KEY = "a" * 64
OTHER = "b" * 64
ROW = RUN_ROW
PROV = {**PROV, "packages": {"numpy": "2"}}


def _result(n: int = 3) -> dict:
    return {
        "wall_time_s": 1.5,
        "summary": {"episodes": n},
        "episodes": {
            "seed": 7,
            "index": list(range(n)),
            "outcome": ["goal"] * n,
            "return": [1.0] * n,
            "steps": [5] * n,
            "time": [10.0] * n,
        },
        "metrics": [(0, "goal_rate", 0.5), (10, "goal_rate", 0.75)],
        "checkpoints": [{"path": "checkpoints/x.pt", "sha256": "f" * 64, "bytes": 12}],
    }


def _start(store, key: str) -> None:
    """The coordinator's step before a job runs: it claims the job under its lease."""
    assert store.claim(key, "h:1:a", "h")


def _counts(sql, url: str, key: str) -> dict[str, int]:
    return {
        t: sql(url, f"select count(*) from {t} where run_key = '{key}'")[0][0]
        for t in ("episodes", "metrics", "checkpoints")
    }


def _run_row(sql, url: str, key: str):
    return sql(
        url,
        "select status, attempts, ended_at, error, summary, wall_time_s, code_version "
        f"from runs where key = '{key}'",
    )[0]


class Boom(RuntimeError):
    pass


def _fail_on(engine, prefix: str):
    """Raise on the first statement starting with `prefix` (case-insensitive), or at COMMIT."""
    seen: list[str] = []

    def before(conn, cursor, statement, parameters, context, executemany):
        seen.append(statement.lstrip().upper()[:40])
        if prefix != "COMMIT" and statement.lstrip().upper().startswith(prefix):
            raise Boom(prefix)

    def commit(conn):
        if prefix == "COMMIT":
            raise Boom(prefix)

    event.listen(engine, "before_cursor_execute", before)
    event.listen(engine, "commit", commit)
    return seen, lambda: (
        event.remove(engine, "before_cursor_execute", before),
        event.remove(engine, "commit", commit),
    )


@pytest.mark.parametrize(
    "where", ["INSERT INTO METRICS", "INSERT INTO CHECKPOINTS", "UPDATE RUNS", "COMMIT"]
)
def test_failure_after_the_episode_inserts_leaves_nothing_of_the_job(store_url, sql, where):
    store = open_store(store_url)
    store.add_sweep("e", "smoke", "sha", "abc", [{**ROW, "key": KEY}, {**ROW, "key": OTHER}])
    _start(store, OTHER)
    store.record_result(OTHER, _result(2), PROV)  # a finished neighbour must stay as it is
    _start(store, KEY)
    before = _run_row(sql, store_url, KEY)
    assert before[0] == "running" and before[1] == 1
    seen, remove = _fail_on(store.engine, where)
    try:
        with pytest.raises(Boom):
            store.record_result(KEY, _result(3), PROV)
    finally:
        remove()
    assert any(s.startswith("INSERT INTO EPISODES") for s in seen)  # it failed after them
    assert _counts(sql, store_url, KEY) == {"episodes": 0, "metrics": 0, "checkpoints": 0}
    assert _run_row(sql, store_url, KEY) == before  # still running, same attempt, no result
    assert _counts(sql, store_url, OTHER) == {"episodes": 2, "metrics": 2, "checkpoints": 1}
    assert _run_row(sql, store_url, OTHER)[0] == "done"


def test_the_same_result_recorded_after_the_failure_is_whole(store_url, sql):
    store = open_store(store_url)
    store.add_sweep("e", "smoke", "sha", "abc", [{**ROW, "key": KEY}])
    _start(store, KEY)
    _, remove = _fail_on(store.engine, "UPDATE RUNS")
    with pytest.raises(Boom):
        store.record_result(KEY, _result(3), PROV)
    remove()
    store.record_result(KEY, _result(3), PROV)
    assert _counts(sql, store_url, KEY) == {"episodes": 3, "metrics": 2, "checkpoints": 1}
    status, attempts, ended_at, error, _, wall, code = _run_row(sql, store_url, KEY)
    assert (status, attempts, error, wall, code) == ("done", 1, None, 1.5, "abc")
    assert ended_at is not None
    q = f"select sum(steps), min(seed) from episodes where run_key = '{KEY}'"
    assert sql(store_url, q)[0] == (15, 7)
