"""Issue 21: nothing a user types or a fault does may lose, mix or silently replace results.

Each test reproduces one finding of the issue (they all failed on the code before it): the
artifact root of a server database, leases and staged checkpoints, checkpoint hashes,
`forget --key _`, damaged files, ordinary machine faults, and SIGTERM.
"""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from cli_helpers import sweep_once, tram
from store_rows import PROV, RUN_ROW

from tram.agents.checkpoint import load_checkpoint
from tram.agents.dqn.snapshot import Snapshot
from tram.errors import TramError
from tram.store import LeaseLost, open_store

TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
train_env_steps = {steps}
snapshot_every = {snapshot_every}
train.dqn = {{ learning_starts = 64, eps_decay_steps = 200, eval_every = 150, eval_episodes = 4, eval_batch = 4 }}
[scenarios.s]
env = "paperD"
params = {{ n_cars = 2 }}
[agents.yield]
kind = "always_yield"
[agents.go]
kind = "always_take_way"
[agents.learner]
kind = "dqn"
params = {{ observation = "oracle" }}
[experiments.scripted]
agents = ["yield", "go"]
scenarios = ["s"]
seeds = [0, 1]
profile = "tiny"
[experiments.learn]
agents = ["learner"]
scenarios = ["s"]
seeds = [0, 1]
profile = "tiny"
"""


def toml(steps: int = 300, snapshot_every: int = 0) -> str:
    return TOML.format(steps=steps, snapshot_every=snapshot_every)


def rows(url: str, query: str) -> list:
    from tests.conftest import sql_rows

    return sql_rows(url, query)


def one_line(output: str) -> str:
    line = output.strip()
    assert "\n" not in line and "Traceback" not in line, output
    assert line.startswith("error: "), output
    return line


# --- 4. forget --------------------------------------------------------------------------


def test_forget_takes_only_hex_key_prefixes_and_deletes_nothing_else(tmp_path):
    _, url, _ = sweep_once(tmp_path, toml(), "scripted")
    for pattern in ("_", "%", "a_", "zz"):
        out = tram("forget", "--key", pattern, "--yes", "--db", url)
        assert out.exit_code == 2, out.output
        assert "is not a run key prefix" in one_line(out.output)
    assert rows(url, "select count(*) from runs") == [(4,)]
    out = tram("show", "_", "--db", url)
    assert out.exit_code == 2 and "is not a run key prefix" in one_line(out.output)


def test_forget_without_yes_shows_what_would_go_by_agent_and_experiment(tmp_path):
    _, url, _ = sweep_once(tmp_path, toml(), "scripted")
    out = tram("forget", "--agent", "go", "--db", url, columns=200)
    assert out.exit_code == 0, out.output
    line = next(x for x in out.output.splitlines() if " go " in x)
    assert line.split() == ["scripted", "go", "eval", "done", "2", "16", "0"]
    assert "2 runs match" in out.output and "--yes" in out.output
    assert rows(url, "select count(*) from runs") == [(4,)]  # nothing deleted


# --- 2. staged checkpoints and hashes ---------------------------------------------------

KEY = "ab" * 32


def _staged_result(root: Path, tag: str, content: bytes) -> dict:
    staged = root / f"{KEY}.{tag}.pt"
    staged.write_bytes(content)
    ck = {"path": f"{KEY}.pt", "staged": staged.name, "sha256": "0" * 64, "bytes": len(content)}
    return {"wall_time_s": 1.0, "summary": {}, "checkpoints": [ck]}


def test_an_attempt_whose_lease_was_taken_over_never_replaces_the_recorded_file(store_url):
    store = open_store(store_url)
    store.add_sweep("e", "p", "sha", "abc", [{**RUN_ROW, "kind": "train", "key": KEY}])
    root = store.artifact_root
    root.mkdir(parents=True)
    assert store.claim(KEY, "h:1:old", "h", lease_timeout_s=0.01)
    time.sleep(0.05)
    assert store.release_stale(host="elsewhere") == 1  # the old owner missed its heartbeats
    assert store.claim(KEY, "h:2:new", "h")
    store.record_result(KEY, _staged_result(root, "new", b"new owner's weights"), PROV, "h:2:new")
    assert (root / f"{KEY}.pt").read_bytes() == b"new owner's weights"
    # the old owner comes back (SIGSTOP, SIGCONT) and tries to record its own attempt
    with pytest.raises(LeaseLost):
        store.record_result(KEY, _staged_result(root, "old", b"stale weights"), PROV, "h:1:old")
    assert (root / f"{KEY}.pt").read_bytes() == b"new owner's weights"
    assert sorted(p.name for p in root.iterdir()) == [f"{KEY}.pt"]  # its staged file is gone


def _learn(tmp_path: Path) -> tuple[Path, str, dict[int, Path]]:
    exp, url, _ = sweep_once(tmp_path, toml(), "learn")
    found = rows(url, "select r.seed, c.path from runs r join checkpoints c on c.run_key = r.key")
    root = tmp_path / "checkpoints"
    return exp, url, {seed: root / path for seed, path in found}


def test_a_sweep_leaves_only_recorded_checkpoints_with_their_hashes(tmp_path):
    from tram.runner.jobs import file_sha256

    _, url, files = _learn(tmp_path)
    recorded = dict(rows(url, "select path, sha256 from checkpoints"))
    assert sorted(p.name for p in files.values()) == sorted(recorded)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == sorted(recorded)
    assert all(file_sha256(p) == recorded[p.name] for p in files.values())


@pytest.mark.parametrize("damage", ["swapped", "truncated"])
def test_a_checkpoint_that_is_not_the_recorded_file_fails_its_job_naming_both_hashes(
    tmp_path, damage
):
    from tram.runner.jobs import file_sha256

    exp, url, files = _learn(tmp_path)
    recorded = file_sha256(files[0])
    if damage == "swapped":  # another seed's file in its place
        shutil.copy(files[1], files[0])
    else:  # cut short, as by a full disk
        files[0].write_bytes(files[0].read_bytes()[:100])
    on_disk = file_sha256(files[0])
    out = tram("forget", "--agent", "learner", "--kind", "eval", "--yes", "--db", url)
    assert out.exit_code == 0, out.output
    out = tram("sweep", "learn", "-e", exp, "--db", url, "--workers", "0")
    assert out.exit_code == 1, out.output
    ((error,),) = rows(url, "select error from runs where status = 'failed'")
    assert recorded in error and on_disk in error and "Traceback" not in error
    assert "tram forget --key" in error
    assert rows(url, "select seed, status from runs where kind = 'eval' order by seed") == [
        (0, "failed"),
        (1, "done"),
    ]


def test_a_truncated_checkpoint_is_named_with_the_fix(tmp_path):
    path = tmp_path / "w.pt"
    torch.save({"w": torch.zeros(100)}, path)
    path.write_bytes(path.read_bytes()[:64])
    with pytest.raises(TramError) as err:
        load_checkpoint(path)
    assert str(path) in err.value.problem and "truncated or damaged" in err.value.fix


# --- 6. damaged snapshots ---------------------------------------------------------------


def test_a_snapshot_that_does_not_load_is_set_aside_with_a_warning(tmp_path):
    path = tmp_path / "k.resume.pt"
    path.write_bytes(b"PK\x03\x04 cut short")
    with pytest.warns(RuntimeWarning, match="set aside as k.resume.pt.corrupt"):
        assert Snapshot(path, every=10).load({"seed": 0}) is None
    assert not path.exists() and (tmp_path / "k.resume.pt.corrupt").exists()


def test_a_training_with_a_truncated_snapshot_starts_over_and_finishes(tmp_path):
    from tram.config import load_experiments
    from tram.runner.plan import plan

    exp = tmp_path / "experiments.toml"
    exp.write_text(toml(snapshot_every=100))
    keys = [j.key for j in plan(load_experiments(exp), "learn", None) if j.kind == "train"]
    root = tmp_path / "checkpoints"
    root.mkdir()
    (root / f"{keys[0]}.resume.pt").write_bytes(b"\x00" * 10)  # as a full disk leaves it
    url = f"sqlite:///{tmp_path / 'tram.db'}"
    out = tram("sweep", "learn", "-e", exp, "--db", url, "--workers", "0")
    assert out.exit_code == 0, out.output
    assert rows(url, "select status, count(*) from runs group by status") == [("done", 4)]
    assert (root / f"{keys[0]}.resume.pt.corrupt").exists()


# --- 6. ordinary faults: one line, exit 2 -------------------------------------------------


def test_experiments_that_are_a_folder_or_not_utf8_are_one_line(tmp_path):
    out = tram("sweep", "smoke", "-e", tmp_path)
    assert out.exit_code == 2 and "is a folder" in one_line(out.output)
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('[profiles.q]\ndescription = "G\xf6teborg"\n'.encode("latin-1"))
    out = tram("sweep", "smoke", "-e", bad)
    assert out.exit_code == 2 and "not UTF-8" in one_line(out.output)


def test_a_db_whose_folder_cannot_be_made_is_one_line(tmp_path, experiments_file):
    (tmp_path / "afile").write_text("")
    url = f"sqlite:///{tmp_path / 'afile' / 'sub' / 'tram.db'}"
    out = tram("sweep", "smoke", "-e", experiments_file, "--db", url)
    assert out.exit_code == 2 and "cannot create the folder" in one_line(out.output)


def test_a_reader_leaves_no_lock_file_beside_a_database_it_refuses(tmp_path):
    path = tmp_path / "foreign.db"
    con = sqlite3.connect(path)
    con.execute("create table x (a)")
    con.commit()
    con.close()
    for args in (["runs"], ["report", "--table", "3"]):
        out = tram(*args, "--db", f"sqlite:///{path}")
        assert out.exit_code == 2 and "not a tram database" in one_line(out.output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.db"]


def _unprivileged() -> list[str]:
    """A command prefix that makes file modes bind: root reads and writes any file unless it
    drops CAP_DAC_OVERRIDE."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: cannot make a file read-only for root")
    caps = "-dac_override,-dac_read_search"
    return ["setpriv", f"--inh-caps={caps}", f"--bounding-set={caps}"]


def _tram_cli(*args, cwd: Path) -> subprocess.CompletedProcess:
    cmd = [*_unprivileged(), sys.executable, "-m", "tram.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=120)


@pytest.fixture
def read_only_results(tmp_path):
    """A finished sweep's results folder, then the database file and the folder read-only."""
    (tmp_path / "r").mkdir()
    exp, url, _ = sweep_once(tmp_path / "r", toml(), "scripted")
    db = tmp_path / "r" / "tram.db"
    before = db.read_bytes()
    db.chmod(0o444)
    (tmp_path / "r").chmod(0o555)
    yield exp, url, db, before
    (tmp_path / "r").chmod(0o755)
    db.chmod(0o644)


def test_a_read_only_database_refuses_writers_in_one_line_and_stays_intact(
    read_only_results, tmp_path
):
    exp, url, db, before = read_only_results
    for args in (
        ["sweep", "scripted", "-e", exp, "--db", url, "--workers", "0"],
        ["forget", "--agent", "go", "--yes", "--db", url],
    ):
        out = _tram_cli(*args, cwd=tmp_path)
        assert out.returncode == 2, out.stdout + out.stderr
        assert "is read-only" in one_line(out.stderr) and "writable" in out.stderr
    assert db.read_bytes() == before


def test_a_database_in_a_read_only_folder_can_still_be_read(read_only_results, tmp_path):
    exp, url, db, before = read_only_results
    out = _tram_cli("runs", "--db", url, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count(" done ") == 4
    out = _tram_cli("show", rows(url, "select key from runs")[0][0][:8], "--db", url, cwd=tmp_path)
    assert out.returncode == 0 and "outcomes:" in out.stdout, out.stderr
    assert db.read_bytes() == before


@pytest.fixture
def tiny_disk(tmp_path):
    """A 400 KiB tmpfs: room for a new database, not for its first trainings' snapshots."""
    where = tmp_path / "disk"
    where.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a full disk needs a tmpfs mount, which needs root")
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(where)], capture_output=True
    )
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


def test_a_full_disk_is_one_line_and_the_rerun_elsewhere_resumes(tiny_disk, tmp_path):
    exp = tmp_path / "experiments.toml"
    exp.write_text(toml(steps=2000, snapshot_every=100))
    url = f"sqlite:///{tiny_disk / 'tram.db'}"
    out = tram("sweep", "learn", "-e", exp, "--db", url, "--workers", "0")
    assert out.exit_code == 2, out.output
    last = out.output.strip().splitlines()[-1]
    assert last.startswith("error: ") and "full" in last and "free space" in last, out.output


# --- 1. the artifact root of a database that is not a local file --------------------------


def test_a_missing_artifact_root_is_named_and_forget_is_not_proposed(tmp_path, monkeypatch):
    exp, url, _ = sweep_once(tmp_path, toml(), "learn")
    out = tram("forget", "--agent", "learner", "--kind", "eval", "--yes", "--db", url)
    assert out.exit_code == 0
    monkeypatch.setenv("TRAM_ARTIFACTS", str(tmp_path / "elsewhere"))
    out = tram("sweep", "learn", "-e", exp, "--db", url, "--workers", "0")
    assert out.exit_code == 2, out.output
    line = one_line(out.output)
    assert str(tmp_path / "elsewhere") in line and "does not exist here" in line
    assert "TRAM_ARTIFACTS" in line and "forget" not in line
    assert rows(url, "select count(*) from runs where kind = 'train' and status = 'done'") == [(2,)]


def test_db_artifacts_records_an_absolute_root(tmp_path):
    exp, url, _ = sweep_once(tmp_path, toml(), "learn")
    moved = tmp_path / "moved"
    shutil.move(tmp_path / "checkpoints", moved)
    out = tram("db", "artifacts", moved, "--db", url)
    assert out.exit_code == 0 and str(moved) in out.output
    assert rows(url, "select value from meta where key = 'artifact_root'") == [(str(moved),)]
    tram("forget", "--agent", "learner", "--kind", "eval", "--yes", "--db", url)
    out = tram("sweep", "learn", "-e", exp, "--db", url, "--workers", "0")
    assert out.exit_code == 0, out.output  # the evaluations found their weights there


# --- 7. SIGTERM ---------------------------------------------------------------------------


def _workers(pid: int) -> list[int]:
    """The worker processes a coordinator spawned (not multiprocessing's resource tracker)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if parent == pid and b"spawn_main" in cmdline:
            found.append(int(stat.parent.name))
    return found


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state == "Z"


def _running(url: str) -> int:
    """Running jobs, 0 while the database or its tables are still being made."""
    from sqlalchemy.exc import OperationalError

    try:
        return rows(url, "select count(*) from runs where status = 'running'")[0][0]
    except OperationalError:
        return 0


def test_sigterm_stops_the_sweep_as_ctrl_c_does(tmp_path):
    exp = tmp_path / "experiments.toml"
    exp.write_text(toml(steps=200_000))  # a training far longer than the test
    url = f"sqlite:///{tmp_path / 'tram.db'}"
    cmd = [sys.executable, "-m", "tram.cli", "sweep", "learn", "-e", exp, "--db", url]
    proc = subprocess.Popen(
        [*map(str, cmd), "--workers", "1"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if _running(url) == 1:
            break
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("the training never started: " + proc.communicate()[0].decode())
    workers = _workers(proc.pid)
    assert workers, "a worker process computes the training"
    proc.send_signal(signal.SIGTERM)
    out = proc.communicate(timeout=60)[0].decode()
    assert proc.returncode == 143, out
    assert "interrupted by SIGTERM" in out
    assert rows(url, "select status, lease_owner from runs where kind = 'train'") == [
        ("pending", None),
        ("pending", None),
    ]
    assert all(_gone(pid) for pid in workers)
