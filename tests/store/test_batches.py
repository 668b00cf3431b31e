"""Claims and results in batches (issue 22: 100,000 jobs at > 2,000 jobs/s), on SQLite and on
PostgreSQL: a batch claim takes each job at most once; a batch of results is all or nothing,
and the coordinator then records each alone, so a bad result fails only its own job."""

from __future__ import annotations

import pytest
from store_rows import PROV, RUN_ROW

from tram.runner import coordinator
from tram.runner.executors import Finished
from tram.store import LeaseLost, open_store

KEYS = [f"{i:064x}" for i in range(6)]


def _result(n: int = 2, index=None) -> dict:
    return {
        "wall_time_s": 0.5,
        "summary": {"episodes": n},
        "episodes": {
            "seed": 3,
            "index": index or list(range(n)),
            "outcome": ["goal"] * n,
            "return": [1.0] * n,
            "steps": [4] * n,
            "time": [8.0] * n,
        },
        "metrics": [(0, "goal_rate", 1.0)],
    }


def _store(url):
    store = open_store(url)
    store.add_sweep("e", "p", "sha", "abc", [{**RUN_ROW, "key": k} for k in KEYS])
    return store


def test_a_batch_claim_takes_only_claimable_jobs_and_each_once(store_url, sql):
    store = _store(store_url)
    assert store.claim(KEYS[0], "b:1:x", "b")  # another coordinator's
    store.record_failure(KEYS[1], "boom", PROV)
    assert store.claim_many(KEYS[:4], "a:1:x", "a") == set(KEYS[2:4])
    assert store.claim_many(KEYS, "c:1:x", "c") == set(KEYS[4:])  # the rest, nothing twice
    assert store.claim_many(KEYS, "d:1:x", "d") == set()
    assert store.claim_many(KEYS[:2], "d:1:x", "d", retry_failed=True) == {KEYS[1]}
    owners = dict(sql(store_url, "select key, lease_owner from runs"))
    assert owners == dict(zip(KEYS, ["b:1:x", "d:1:x", "a:1:x", "a:1:x", "c:1:x", "c:1:x"]))
    attempts = dict(sql(store_url, "select key, attempts from runs"))
    assert attempts == dict(zip(KEYS, [1, 1, 1, 1, 1, 1]))
    store.close()


def test_a_batch_of_results_is_recorded_whole(store_url, sql):
    store = _store(store_url)
    assert store.claim_many(KEYS, "a:1:x", "a") == set(KEYS)
    store.record_results([(k, _result(2), PROV) for k in KEYS[:4]], owner="a:1:x")
    assert sql(store_url, "select count(*) from episodes") == [(8,)]
    assert sql(store_url, "select count(*) from metrics") == [(4,)]
    done = sql(store_url, "select key, wall_time_s, code_version, lease_owner from runs")
    assert sorted(r for r in done if r[1] is not None) == [(k, 0.5, "abc", None) for k in KEYS[:4]]
    assert sql(store_url, "select status, count(*) from runs group by status order by status") == [
        ("done", 4),
        ("running", 2),
    ]
    store.close()


@pytest.mark.parametrize("fault", ["bad_value", "lease_lost"])
def test_a_failing_batch_leaves_nothing_of_any_of_its_jobs(store_url, sql, fault):
    store = _store(store_url)
    assert store.claim_many(KEYS[:3], "a:1:x", "a") == set(KEYS[:3])
    items = [(k, _result(2), PROV) for k in KEYS[:3]]
    if fault == "bad_value":  # a duplicate episode index: the unique index refuses it
        items[1] = (KEYS[1], _result(2, index=[0, 0]), PROV)
        expected = Exception
    else:  # another coordinator took one lease over
        store.release([KEYS[2]])
        assert store.claim(KEYS[2], "b:1:x", "b")
        expected = LeaseLost
    with pytest.raises(expected):
        store.record_results(items, owner="a:1:x")
    assert sql(store_url, "select count(*) from episodes") == [(0,)]
    assert sql(store_url, "select count(*) from metrics") == [(0,)]
    assert sql(store_url, "select count(*) from runs where status = 'done'") == [(0,)]
    store.close()


class _Together:
    """An executor whose jobs all finish in the same poll, as a pool's do when they end at
    once; the job of `bad_key` returns a result the database refuses."""

    def __init__(self, slots: int, bad_key: str):
        self.slots, self.bad_key, self.queue = slots, bad_key, []

    def submit(self, token, payload):
        self.queue.append(token)

    def poll(self, timeout):
        done, self.queue = self.queue, []
        bad = _result(2, index=[0, 0])
        return [
            Finished(t, {"ok": True, "result": bad if t == self.bad_key else _result()})
            for t in done
        ]

    def cancel(self, token):
        self.queue.remove(token)

    def shutdown(self, kill=False):
        self.queue = []


def test_a_bad_result_in_a_batch_fails_only_its_job(store_url, sql):
    """The coordinator records the results of one poll as a batch; the database refuses one
    of them: that job fails with the reason, the others are done, each with its rows."""
    from tram.runner.plan import Job

    store = _store(store_url)
    jobs = [
        Job(key=k, kind="eval", experiment="e", agent="a", agent_kind="always_yield",
            scenario="s", seed=0, config={"x": 1, "episodes": 2})
        for k in KEYS
    ]  # fmt: skip
    summary = coordinator.run_jobs(
        store, jobs, workers=0, eval_batch=2, executor=_Together(slots=6, bad_key=KEYS[3])
    )
    assert summary.ran == 5 and [j.key for j, _ in summary.failed] == [KEYS[3]]
    assert "recording the result failed" in summary.failed[0][1]
    assert dict(sql(store_url, "select key, status from runs")) == {
        k: "failed" if k == KEYS[3] else "done" for k in KEYS
    }
    per_run = dict(sql(store_url, "select run_key, count(*) from episodes group by run_key"))
    assert per_run == {k: 2 for k in KEYS if k != KEYS[3]}
    assert sql(store_url, "select max(attempts) from runs") == [(1,)]
    store.close()
