"""`tram sweep --executor ray` on a real local Ray cluster (tests/ray_cluster.py: one head node
with 2 CPUs for the whole test run): the same results as the local pool, a worker killed with
kill -9 mid-job retried with nothing lost, a dead task failing its job after the bounded
retries, and a killed coordinator resumed with every job done exactly once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from cli_helpers import SCRIPTED_TOML, tram

from tests.conftest import ROOT, sql_rows


def _toml(folder: Path, episodes: int = 8, seeds: str = "[0, 1]", extra: str = "") -> Path:
    exp = folder / "experiments.toml"
    exp.write_text(SCRIPTED_TOML.format(episodes=episodes, seeds=seeds, eval_batch=32) + extra)
    return exp


def _results(url: str) -> dict:
    """Per run key: its status and its episodes' outcomes, in order."""
    runs = dict(sql_rows(url, "select key, status from runs"))
    episodes: dict[str, list] = {k: [] for k in runs}
    query = (
        "select run_key, seed, outcome, episode_return, steps, time_s, success_time_s, "
        '"values" from episodes order by run_key, "index"'
    )
    for key, *values in sql_rows(url, query):
        episodes[key].append(tuple(values))
    return {k: (runs[k], episodes[k]) for k in runs}


def test_the_options_say_what_they_need(tmp_path):
    exp = _toml(tmp_path)
    url = f"sqlite:///{tmp_path / 'x.db'}"
    r = tram("sweep", "e", "-e", exp, "--db", url, "--address", "auto")
    assert r.exit_code == 2 and "--executor ray" in r.output
    r = tram("sweep", "e", "-e", exp, "--db", url, "--executor", "ray", "--workers", "0")
    assert r.exit_code == 2 and "in this process" in r.output
    assert not (tmp_path / "x.db").exists()


def test_an_address_where_no_cluster_listens_is_one_line_and_claims_nothing(tmp_path, ray_address):
    from pg_server import _free_port

    exp = _toml(tmp_path)
    url = f"sqlite:///{tmp_path / 'x.db'}"
    nowhere = f"127.0.0.1:{_free_port()}"
    r = tram("sweep", "e", "-e", exp, "--db", url, "--executor", "ray", "--address", nowhere)
    assert r.exit_code == 2, r.output
    assert f"error: no Ray cluster answers at {nowhere}" in r.output and "Traceback" not in r.output
    assert sql_rows(url, "select status, count(*) from runs group by status") == [("pending", 6)]


#: A plug-in of one scripted kind whose first agent, built in a job, writes its worker's pid
#: and waits to be killed; every later one (a retry, another seed) notes its pid and yields.
PROBE_PLUGIN = """
from tram.contract.plugins import Plugin
PLUGIN = Plugin(name="ray-probe", description="a rule that waits to be killed once",
                agent_modules=("ray_probe_agents",))
"""
PROBE_AGENTS = """
import os, time
from pathlib import Path
from tram.agents.paper_d.scripted import AlwaysYield
from tram.agents.scripted_kind import scripted_kind
from tram.contract.agents import register_agent_kind

class Probe(AlwaysYield):
    def __init__(self, layout=None, folder: str = ""):
        super().__init__(layout)
        with open(Path(folder) / "pids", "a") as f:
            f.write(f"{os.getpid()}\\n")
        try:  # the first one: wait for kill -9
            fd = os.open(Path(folder) / "started", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        time.sleep(120)

register_agent_kind(scripted_kind("ray_probe", "ray_probe_agents.Probe", "waits once",
                                  ("paperD",)))
"""


@pytest.fixture
def probe(tmp_path, monkeypatch) -> Path:
    """The probe plug-in through $TRAM_PLUGINS and PYTHONPATH (which the Ray workers get
    too); its folder, where the pids go. The agent registry as it was afterwards."""
    from tram.contract import agents, plugins

    plug = tmp_path / "plug"
    plug.mkdir()
    (plug / "ray_probe_plugin.py").write_text(PROBE_PLUGIN)
    (plug / "ray_probe_agents.py").write_text(PROBE_AGENTS)
    monkeypatch.setenv("TRAM_PLUGINS", "ray_probe_plugin")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(plug), str(ROOT)]))
    monkeypatch.syspath_prepend(str(plug))
    saved = dict(agents.AGENT_KINDS)
    plugins.reset()
    yield plug
    plugins.reset()
    agents.AGENT_KINDS.clear()
    agents.AGENT_KINDS.update(saved)
    for name in ("ray_probe_plugin", "ray_probe_agents"):
        sys.modules.pop(name, None)


def _kill_when_started(folder: Path, killed: list[int]) -> threading.Thread:
    def kill() -> None:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            started = folder / "started"
            if started.exists() and started.read_text():
                pid = int(started.read_text())
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.05)

    thread = threading.Thread(target=kill, daemon=True)
    thread.start()
    return thread


def test_a_sweep_on_ray_with_a_worker_killed_mid_job_records_what_the_local_pool_does(
    tmp_path, ray_address, probe
):
    extra = f'[agents.probe]\nkind = "ray_probe"\nparams = {{ folder = "{probe}" }}\n'
    exp = _toml(tmp_path, extra=extra)
    exp.write_text(exp.read_text().replace('["yield", "go", "gap"]', '["probe", "go", "gap"]'))
    ray, local = f"sqlite:///{tmp_path / 'ray.db'}", f"sqlite:///{tmp_path / 'local.db'}"
    killed: list[int] = []
    killer = _kill_when_started(probe, killed)
    r = tram("sweep", "e", "-e", exp, "--db", ray, "--executor", "ray", "--address", ray_address)
    killer.join(timeout=5)
    assert killed and killed[0] != os.getpid(), "the probe never started in a Ray worker"
    assert r.exit_code == 0, r.output
    assert "6 ran, 0 failed" in r.output
    pids = [int(p) for p in (probe / "pids").read_text().split()]
    assert len(pids) == 3 and pids.count(killed[0]) == 1  # 2 seeds and a retry elsewhere
    # the same plan in this process (the probe has been killed once: it just yields now)
    r = tram("sweep", "e", "-e", exp, "--db", local, "--workers", "0")
    assert r.exit_code == 0, r.output
    got, want = _results(ray), _results(local)
    assert got == want and len(got) == 6
    assert all(status == "done" and len(eps) == 8 for status, eps in got.values())
    # the coordinator recorded each run, with its provenance
    (row,) = sql_rows(ray, "select count(*) from runs where host is not null and packages != ''")
    assert row == (6,)


class Stop(KeyboardInterrupt):
    """What a coordinator's SIGTERM handler raises (`coordinator.Terminated`)."""


def _raise_stop(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Stop()


def test_a_task_whose_worker_dies_every_time_fails_its_job_in_one_line(ray_address):
    """... and a SIGTERM while `poll` waits in Ray reaches the coordinator as its handler's
    exception, not as the plain KeyboardInterrupt Ray makes of it (Ctrl-C)."""
    from tram.runner.executors import Finished
    from tram.runner.ray_executor import RayExecutor

    def die(payload, report):  # a nested function: Ray ships it by value
        os.kill(os.getpid(), signal.SIGKILL)

    def work(payload, report):
        report("episodes", 3)
        report("episodes", 4)
        return {"ok": True, "result": payload["n"] * 2}

    ex = RayExecutor(die, address=ray_address, max_retries=1)
    try:
        assert ex.slots == 2
        ex.submit("dies", {"n": 0})
        events = []
        deadline = time.monotonic() + 60
        while not any(isinstance(e, Finished) for e in events) and time.monotonic() < deadline:
            events += ex.poll(timeout=0.5)
        ex.fn = work
        ex.submit("works", {"n": 21})
        while len([e for e in events if isinstance(e, Finished)]) < 2:
            assert time.monotonic() < deadline
            events += ex.poll(timeout=0.5)
        ex.fn = lambda payload, report: time.sleep(60)
        ex.submit("sleeps", {})
        previous = signal.signal(signal.SIGTERM, _raise_stop)
        try:
            threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGTERM)).start()
            with pytest.raises(Stop):
                ex.poll(timeout=30)  # blocks in ray.wait
        finally:
            signal.signal(signal.SIGTERM, previous)
    finally:
        ex.shutdown()
    (died,) = [e for e in events if e.token == "dies"]
    assert died.outcome["ok"] is False
    error = died.outcome["error"]
    assert "\n" not in error and "died on each of its 2 attempts" in error, error
    progress, finished = [e for e in events if e.token == "works"]
    assert (progress.name, progress.n) == ("episodes", 7)  # coarse: the job's total, at its end
    assert finished.outcome == {"ok": True, "result": 42}


def test_a_killed_coordinator_is_resumed_with_every_job_done_once(tmp_path, ray_address):
    n_seeds, episodes = 4, 1000
    exp = _toml(tmp_path, episodes=episodes, seeds=str(list(range(n_seeds))))
    n_jobs = 3 * n_seeds
    url = f"sqlite:///{tmp_path / 'ray.db'}"
    cmd = [sys.executable, "-m", "tram.cli", "sweep", "e", "-e", str(exp), "--db", url,
           "--executor", "ray", "--address", ray_address]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    deadline = time.time() + 60
    done = 0
    while time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
        try:
            done = sql_rows(url, "select count(*) from runs where status = 'done'")[0][0]
        except Exception:  # noqa: BLE001 - the database may not exist yet
            continue
        if done >= 1:
            break
    assert proc.poll() is None, "the sweep finished before it could be killed: make jobs longer"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = dict(sql_rows(url, "select key, ended_at from runs where status = 'done'"))
    assert 1 <= len(before) < n_jobs
    assert sql_rows(url, "select count(*) from runs where status = 'running'")[0][0] >= 1
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{len(before)} already done, {n_jobs - len(before)} ran" in " ".join(r.stdout.split())
    assert sql_rows(url, "select status, count(*) from runs group by status") == [("done", n_jobs)]
    after = dict(sql_rows(url, "select key, ended_at from runs"))
    assert all(after[k] == v for k, v in before.items()), "a finished job was recomputed"
    assert sql_rows(url, "select count(*) from episodes")[0][0] == n_jobs * episodes
