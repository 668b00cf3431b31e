"""End to end: sweep, resume after kill -9, failures, bad input leaves the database intact."""

import gc
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from cli_helpers import SCRIPTED_TOML, tram


def write(tmp_path, episodes=8, seeds="[0, 1]"):
    p = tmp_path / "experiments.toml"
    p.write_text(SCRIPTED_TOML.format(episodes=episodes, seeds=seeds, eval_batch=32))
    return p


def test_sweep_runs_then_reruns_nothing(sql, tmp_path, store_url):
    exp = write(tmp_path)
    r = tram("sweep", "e", "-e", exp, "--db", store_url, "--workers", "0")
    assert r.exit_code == 0, r.output
    assert sql(store_url, "select status, count(*) from runs group by status") == [("done", 6)]
    assert sql(store_url, "select count(*) from episodes")[0][0] == 6 * 8
    ended = sql(store_url, "select key, ended_at from runs order by key")
    r = tram("sweep", "e", "-e", exp, "--db", store_url, "--workers", "0")
    assert r.exit_code == 0 and "6 already done, 0 ran" in r.output
    assert sql(store_url, "select key, ended_at from runs order by key") == ended
    assert sql(store_url, "select count(*) from episodes")[0][0] == 6 * 8
    # Each run carries provenance.
    (row,) = sql(store_url, "select code_version, packages, host from runs limit 1")
    assert row[0] and "numpy" in row[1] and row[2]


def test_dry_run_prints_plan_without_running(sql, tmp_path, db_url):
    exp = write(tmp_path)
    r = tram("sweep", "e", "-e", exp, "--db", db_url, "--dry-run")
    assert r.exit_code == 0
    assert "6 jobs" in r.output and "yield" in r.output
    assert not Path(db_url.removeprefix("sqlite:///")).parent.exists()  # nor its folder


def _settled(path: Path) -> bool:
    """Every write is in the database file itself: no WAL frames left for a later close."""
    wal = path.with_name(path.name + "-wal")
    return not wal.exists() or wal.stat().st_size == 0


def test_bad_input_exit_2_and_database_intact(sql, tmp_path, db_url):
    exp = write(tmp_path)
    path = Path(db_url.removeprefix("sqlite:///"))
    # With the collector off, only tram itself can close the accepted command's connections:
    # a command that leaves them open leaves a WAL that whoever closes the last connection
    # later checkpoints into the file (that made this test flaky).
    gc.disable()
    try:
        assert tram("sweep", "e", "-e", exp, "--db", db_url, "--workers", "0").exit_code == 0
        assert _settled(path), "the accepted command left WAL frames behind"
    finally:
        gc.enable()
    before = path.read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text(exp.read_text().replace('kind = "time_gap"', 'kind = "warp_drive"'))
    r = tram("sweep", "e", "-e", bad, "--db", db_url)
    assert r.exit_code == 2
    assert "warp_drive" in r.output and "valid:" in r.output
    r = tram("sweep", "nope", "-e", exp, "--db", db_url)
    assert r.exit_code == 2 and "unknown experiment 'nope'" in r.output
    r = tram("show", "0123abcd", "--db", db_url)  # rejected after opening the database
    assert r.exit_code == 2 and "no run matches" in r.output
    gc.collect()  # finalize anything the rejected commands left open, as a later run would
    assert _settled(path)
    assert path.read_bytes() == before


def test_failing_job_is_recorded_and_sweep_goes_on(sql, tmp_path, db_url, monkeypatch):
    from tram.runner import jobs

    real = jobs.run_eval

    def flaky(config, *a, **k):
        if config["agent"]["name"] == "gap":
            raise RuntimeError("injected failure")
        return real(config, *a, **k)

    monkeypatch.setattr(jobs, "run_eval", flaky)
    exp = write(tmp_path)
    r = tram("sweep", "e", "-e", exp, "--db", db_url, "--workers", "0")
    assert r.exit_code == 1
    assert "injected failure" in r.output
    assert dict(sql(db_url, "select status, count(*) from runs group by status")) == {
        "done": 4,
        "failed": 2,
    }
    (err,) = sql(db_url, "select error from runs where status = 'failed' limit 1")
    assert "Traceback" in err[0] and "injected failure" in err[0]
    # Not retried unless asked.
    r = tram("sweep", "e", "-e", exp, "--db", db_url, "--workers", "0")
    assert r.exit_code == 1 and "0 ran" in r.output
    monkeypatch.setattr(jobs, "run_eval", real)
    r = tram("sweep", "e", "-e", exp, "--db", db_url, "--workers", "0", "--retry-failed")
    assert r.exit_code == 0, r.output
    assert sql(db_url, "select status, count(*) from runs group by status") == [("done", 6)]


def test_resume_after_sigkill(sql, tmp_path, store_url):
    """kill -9 the coordinator mid-sweep; the re-run finishes with nothing lost or redone."""
    n_seeds, episodes = 6, 3000
    exp = write(tmp_path, episodes=episodes, seeds=str(list(range(n_seeds))))
    n_jobs = 3 * n_seeds
    cmd = [
        sys.executable,
        "-m",
        "tram.cli",
        "sweep",
        "e",
        "-e",
        str(exp),
        "--db",
        store_url,
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
        try:
            if sql(store_url, "select count(*) from runs where status = 'done'")[0][0] >= 1:
                break
        except Exception:  # noqa: BLE001 - the database may not exist yet
            continue
    assert proc.poll() is None, "sweep finished before it could be killed: make jobs longer"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = dict(sql(store_url, "select key, ended_at from runs where status = 'done'"))
    assert 1 <= len(before) < n_jobs
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert sql(store_url, "select status, count(*) from runs group by status") == [("done", n_jobs)]
    after = dict(sql(store_url, "select key, ended_at from runs"))
    assert all(after[k] == v for k, v in before.items()), "a finished job was recomputed"
    assert sql(store_url, "select count(*) from episodes")[0][0] == n_jobs * episodes
    assert (
        sql(
            store_url,
            'select count(*) from (select run_key, "index" from episodes '
            'group by run_key, "index" having count(*) > 1) as twice',
        )[0][0]
        == 0
    )


def test_forget_makes_the_next_sweep_redo_those_runs(sql, tmp_path, store_url):
    exp = write(tmp_path)
    assert tram("sweep", "e", "-e", exp, "--db", store_url, "--workers", "0").exit_code == 0
    r = tram("forget", "--db", store_url)
    assert r.exit_code == 2 and "at least one filter" in r.output
    r = tram("forget", "--agent", "gap", "--db", store_url)
    assert r.exit_code == 0 and "2 runs match" in r.output
    assert sql(store_url, "select count(*) from runs")[0][0] == 6  # a dry run deletes nothing
    r = tram("forget", "--agent", "gap", "--db", store_url, "--yes")
    assert r.exit_code == 0 and "forgot 2 runs" in r.output
    assert sql(store_url, "select count(*) from runs")[0][0] == 4
    assert sql(store_url, "select count(*) from episodes")[0][0] == 4 * 8
    r = tram("sweep", "e", "-e", exp, "--db", store_url, "--workers", "0")
    assert r.exit_code == 0 and "4 already done, 2 ran" in r.output


def test_a_worker_that_dies_fails_its_job_and_the_sweep_goes_on(sql, tmp_path, db_url):
    """A worker killed mid-job (as by the OOM killer) fails that job; the rest still run."""
    exp = write(tmp_path)
    # Spawned workers import sitecustomize from PYTHONPATH: there, evaluating agent "gap"
    # kills the worker process outright.
    (tmp_path / "sitecustomize.py").write_text(
        "import os\n"
        "import tram.runner.jobs as jobs\n"
        "_real = jobs.run_eval\n"
        "def _run_eval(config, *a, **k):\n"
        "    if config['agent']['name'] == 'gap':\n"
        "        os._exit(9)\n"
        "    return _real(config, *a, **k)\n"
        "jobs.run_eval = _run_eval\n"
    )
    # prepended: a PYTHONPATH already set (tools/mutation.py: the snapshot's tram) still holds
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])),
    }
    cmd = [
        sys.executable,
        "-m",
        "tram.cli",
        "sweep",
        "e",
        "-e",
        str(exp),
        "--db",
        db_url,
        "--workers",
        "2",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300, env=env)
    assert r.returncode == 1, r.stdout + r.stderr
    # Exactly the jobs whose worker died failed; every other job ran in the same sweep.
    statuses = dict(sql(db_url, "select status, count(*) from runs group by status"))
    assert statuses == {"done": 4, "failed": 2}
    assert sql(db_url, "select count(*) from runs where agent = 'gap' and status = 'failed'") == [
        (2,)
    ]
    assert all(
        "worker process died" in e
        for (e,) in sql(db_url, "select error from runs where status = 'failed'")
    )
    # Jobs that shared the broken pool went back to pending and ran: re-running finishes all.
    (tmp_path / "sitecustomize.py").unlink()
    r = subprocess.run(
        cmd + ["--retry-failed"], capture_output=True, text=True, cwd=tmp_path, timeout=300, env=env
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert sql(db_url, "select status, count(*) from runs group by status") == [("done", 6)]


def test_database_of_another_schema_version_is_refused_by_the_cli(tmp_path, db_url):
    from tram.store import open_store
    from tram.store.models import Meta

    store = open_store(db_url)
    with store.sessions.begin() as s:
        s.get(Meta, "schema_version").value = "0"
    store.engine.dispose()
    path = Path(db_url.removeprefix("sqlite:///"))
    before = path.read_bytes()
    for args in (["sweep", "e", "-e", write(tmp_path)], ["report", "--table", "3"], ["runs"]):
        r = tram(*args, "--db", db_url)
        assert r.exit_code == 2, (args, r.output)
        assert "schema version 0" in r.output and "new --db" in r.output
    assert path.read_bytes() == before
