"""`tram sweep smoke` on a local Ray cluster against the local process pool, same workers.

    OMP_NUM_THREADS=1 python bench/bench_ray_smoke.py [--experiment smoke] [--workers 2]
                                                      [--repeats 1]

Starts one Ray head node on 127.0.0.1 with `--workers` CPUs (tests/ray_cluster.py's cluster:
its own temp dir and token; killed by pid at the end), then times `tram sweep EXPERIMENT` as a
fresh process on a fresh SQLite database, once with `--workers N` (the local pool) and once
with `--executor ray --address HOST:PORT`, in interleaved pairs (local, ray, local, ray, ...)
so load from other processes hits both alike. The cluster's own start-up (~10-20 s) is timed
apart: a cluster outlives many sweeps. Checks that both record the same runs: run keys,
statuses and every episode's outcome, return and length. Prints each wall time and the
ratio ray/local per pair and for the medians; exits 1 if the results differ.

Measured on this 2-core AMD EPYC with other sessions' processes running (load average ~8):
see the numbers in the issue's report; the target is ray/local <= 1.5x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the test cluster's helper

from ray_cluster import RayCluster  # noqa: E402
from sqlalchemy import create_engine, text  # noqa: E402


def sweep(experiment: str, db: Path, args: list[str], env: dict) -> float:
    cmd = [sys.executable, "-m", "tram.cli", "sweep", experiment, "--db", f"sqlite:///{db}"]
    t = time.perf_counter()
    out = subprocess.run(
        [*cmd, *args], cwd=ROOT, env=env, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - t
    if out.returncode != 0:
        sys.exit(f"sweep {' '.join(args)} failed ({out.returncode}):\n{out.stdout}{out.stderr}")
    return wall


def results(db: Path) -> dict:
    """Per run key: status and the episodes' (outcome, return, steps), in order."""
    engine = create_engine(f"sqlite:///{db}")
    with engine.connect() as c:
        runs = dict(c.execute(text("select key, status from runs")).all())
        eps: dict[str, list] = {k: [] for k in runs}
        rows = c.execute(
            text(
                "select run_key, outcome, episode_return, steps from episodes "
                'order by run_key, "index"'
            )
        )
        for key, *values in rows:
            eps[key].append(tuple(values))
    engine.dispose()
    return {k: (runs[k], eps[k]) for k in runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--experiment", default="smoke")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    cpu = next(
        (line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
         if line.startswith("model name")),
        "?",
    )  # fmt: skip
    print(f"{a.experiment}: {a.workers} workers, {os.cpu_count()} cores ({cpu}), "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip
    cluster = RayCluster(num_cpus=a.workers)
    t = time.perf_counter()
    cluster.start()
    print(f"ray cluster start: {time.perf_counter() - t:.1f} s at {cluster.address}", flush=True)
    env = {**os.environ, **cluster.env}
    pairs: list[tuple[float, float]] = []
    try:
        with tempfile.TemporaryDirectory(prefix="tram-bench-ray-") as tmp:
            for i in range(a.repeats):
                local_db, ray_db = Path(tmp, f"local{i}.db"), Path(tmp, f"ray{i}.db")
                local = sweep(a.experiment, local_db, ["--workers", str(a.workers)], env)
                ray = sweep(
                    a.experiment, ray_db, ["--executor", "ray", "--address", cluster.address], env
                )
                same = results(local_db) == results(ray_db)
                pairs.append((local, ray))
                print(f"pair {i}: local pool {local:.1f} s, ray {ray:.1f} s, "
                      f"ray/local {ray / local:.2f}x, same results: {same}", flush=True)  # fmt: skip
                if not same:
                    sys.exit(1)
    finally:
        cluster.stop()
    local = statistics.median(p[0] for p in pairs)
    ray = statistics.median(p[1] for p in pairs)
    print(f"median: local pool {local:.1f} s, ray {ray:.1f} s, ray/local {ray / local:.2f}x")


if __name__ == "__main__":
    main()
