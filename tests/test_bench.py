"""The benchmarks run (tiny budgets): they call the simulator and training APIs as scripts, so
an API change that leaves one behind fails here, not when somebody next times something."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"

RUNS = {
    "bench_env.py": ["--sizes", "2", "--repeats", "1", "--seconds", "0.001"],
    "bench_env_c.py": ["--sizes", "2", "--repeats", "1", "--seconds", "0.001"],
    "bench_env_stg.py": ["--sizes", "2", "--repeats", "1", "--seconds", "0.001"],
    "bench_dqn.py": [
        "--repeats",
        "1",
        "--grad-steps",
        "2",
        "--warmup",
        "1",
        "--train-steps",
        "64",
        "--goal-budget",
        "64",
    ],
    "bench_drqn.py": ["--repeats", "1", "--grad-steps", "2", "--warmup", "1", "--replay", "512"],
    # exits non-zero if the compiled cvxpy problem recompiled (its own check)
    "bench_mle_weights.py": ["--quick"],
    # exits non-zero if a job did not run exactly once; PostgreSQL where a server can start
    "bench_coordinator_scale.py": ["--quick"],
    # exits non-zero if the compiled MPC problem recompiled or the batched statuses differ
    "bench_mpc.py": ["--quick"],
    # DRQN + MPC against DRQN + SM on a few hundred env steps (the 3x target's ratio)
    "bench_paper_b_train.py": ["--smoke"],
}


@pytest.mark.parametrize("script", sorted(RUNS))
def test_benchmark_runs_and_prints_ratios(script):
    if not (BENCH / script).exists():
        pytest.skip("no bench/ in this tree")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, str(BENCH / script), *RUNS[script]],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert re.search(r"\d\.\d+x", out.stdout), out.stdout  # rates beside their ratios
