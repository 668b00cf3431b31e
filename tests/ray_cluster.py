"""A throwaway local Ray cluster for the tests of `--executor ray` (tests/runner/test_ray_executor.py).

`ray_cluster` (session scope) starts one head node per test run, so Ray's start-up (~15 s on 2
cores) is paid once: `ray start --head --num-cpus 2` on 127.0.0.1 and a free port, without a
dashboard or usage stats, with its sockets, logs and session files in a private temp dir. Ray
has token authentication on by default: the cluster gets a fresh random token, which the
tests' drivers and subprocesses are handed in their environment (`RayCluster.env`), and it binds
the loopback address only (Ray replaces 127.0.0.1 by the host's routable address unless
RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0, its single-node mode). When the session ends every process
of that cluster is killed by its pid: `ray start` runs in a session of its own, and the
cluster's processes (GCS, raylet, agents, workers) are the ones in it. `ray stop --force` is not
used: it kills every Ray process of the machine by name, other people's clusters included.

`ray_address` gives a test the address, with the cluster's variables set in os.environ. Where
Ray is not importable, or the cluster does not start, the tests that use it are skipped with
the reason (TRAM_REQUIRE_RAY=1 makes that a failure instead, for a CI that installs Ray).
"""

from __future__ import annotations

import importlib.util
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from pg_server import _free_port


class RayCluster:
    def __init__(self, num_cpus: int = 2):
        self.num_cpus = num_cpus
        self.folder = Path(tempfile.mkdtemp(prefix="tram-ray-"))  # short: Ray's socket paths
        self.port = 0
        self.sid: int | None = None
        self.env = {
            "RAY_AUTH_TOKEN": secrets.token_hex(32),
            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",  # single node, on 127.0.0.1
            "RAY_USAGE_STATS_ENABLED": "0",
        }

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def start(self) -> None:
        ray = Path(sys.executable).with_name("ray")
        for _ in range(3):  # a free port may be taken before Ray binds it
            self.port = _free_port()
            cmd = [
                str(ray) if ray.exists() else "ray", "start", "--head",
                "--node-ip-address", "127.0.0.1", "--port", str(self.port), "--num-cpus", str(self.num_cpus),
                "--include-dashboard=false", "--disable-usage-stats",
                "--temp-dir", str(self.folder),
            ]  # fmt: skip
            proc = subprocess.Popen(
                cmd,
                env={**os.environ, **self.env},
                cwd=self.folder,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its daemons stay in this session: killed by it
            )
            self.sid = proc.pid
            out = proc.communicate(timeout=120)[0].decode(errors="replace")
            if proc.returncode == 0:
                return
            self.stop()
            if "already" not in out and "in use" not in out:
                break
        raise RuntimeError(f"ray start failed: {out.strip()[-800:]}")

    def processes(self) -> list[int]:
        """The pids of this cluster: the processes in the session `ray start` made."""
        found = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == self.sid and fields[0] != "Z":
                found.append(int(stat.parent.name))
        return found

    def stop(self) -> None:
        if self.sid is not None:
            for _ in range(3):
                pids = self.processes()
                if not pids:
                    break
                for pid in pids:
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                time.sleep(0.2)
        shutil.rmtree(self.folder, ignore_errors=True)


def missing() -> str | None:
    if importlib.util.find_spec("ray") is None:
        return "ray is not installed (pip install 'tram[ray]')"
    return None


def _unavailable(reason: str):
    if os.environ.get("TRAM_REQUIRE_RAY"):
        pytest.fail(f"TRAM_REQUIRE_RAY is set but Ray is unavailable: {reason}")
    pytest.skip(f"Ray unavailable: {reason}")


@pytest.fixture(scope="session")
def ray_cluster():
    """A local Ray head node with 2 CPUs for this test run (skips its tests if none starts)."""
    if reason := missing():
        _unavailable(reason)
    cluster = RayCluster()
    try:
        cluster.start()
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        cluster.stop()
        _unavailable(f"the test cluster did not start: {exc}")
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture
def ray_address(ray_cluster: RayCluster, monkeypatch) -> str:
    """The test cluster's address; its token and settings in this process's environment."""
    for key, value in ray_cluster.env.items():
        monkeypatch.setenv(key, value)
    return ray_cluster.address
