"""What the simulator benchmarks share (bench_env.py for Paper D, bench_env_c.py for Paper C):
one thread, the same action sequence for every contender, median env steps/s over repeats,
the per-environment Python reference and each backend of the vectorised env in one process.

A script imports this module before numpy (`python bench/x.py` puts bench/ on sys.path), so
the thread variables below hold: the simulators do no BLAS work, numpy's elementwise loops and
numba run on one core.
"""

from __future__ import annotations

import os

for _var in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
):
    os.environ[_var] = "1"

import argparse
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

#: (E, n) -> (n, E) actions: a fixed mix so that every outcome occurs
Actions = Callable[[int, int], np.ndarray]


def parser(doc: str) -> argparse.ArgumentParser:
    """--sizes, --repeats, --seconds; a script adds its own options."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 256, 4096])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=0.5, help="approximate duration of one repeat")
    return ap


def time_env(env: Any, actions_for: Actions, E: int, seconds: float, repeats: int) -> float:
    """Median env steps/s over `repeats` runs of about `seconds` each (same action sequence)."""
    env.reset(seed=0)
    t0 = time.perf_counter()
    env.step(actions_for(E, 1)[0])  # warm-up (numba compiles, or loads its cache, here)
    probe = max(time.perf_counter() - t0, 1e-6)
    n = int(min(max(3, seconds / probe), 20_000))
    acts = actions_for(E, n)
    rates = []
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for k in range(n):
            env.step(acts[k])
        rates.append(n * E / (time.perf_counter() - t0))
    return statistics.median(rates)


def compare(
    setting: str,
    kernel: str,
    reference: Callable[[int], Any],
    vectorised: Callable[[int, str], Any],
    actions_for: Actions,
    args: argparse.Namespace,
) -> None:
    """Print the machine and `setting`, then one row per batch size E: the reference's rate,
    each backend's (numba where `kernel` imports), and each one's ratio to the reference.
    `reference(E)` and `vectorised(E, backend)` build the envs (seed 0)."""
    from tram.sim.backend import resolve_backend

    backends = ["numpy"] + (["numba"] if resolve_backend("auto", kernel=kernel) == "numba" else [])
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.processor() or platform.machine()}"
    )
    print(f"{setting}, single thread, median of {args.repeats}")
    print(
        f"{'E':>6} {'reference':>12} "
        + " ".join(f"{b:>12}" for b in backends)
        + "   ratio(each/ref)"
    )
    for E in args.sizes:
        ref = time_env(reference(E), actions_for, E, args.seconds, args.repeats)
        rates = [
            time_env(vectorised(E, b), actions_for, E, args.seconds, args.repeats) for b in backends
        ]
        print(
            f"{E:>6} {ref:>12,.0f} "
            + " ".join(f"{r:>12,.0f}" for r in rates)
            + "   "
            + " ".join(f"{r / ref:6.1f}x" for r in rates)
        )
