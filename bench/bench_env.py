"""Throughput of the Paper D intersection simulator: env steps per second on one thread.

One env step = one decision step (dt_decision = 2 s) of one environment, all physics substeps,
observation noise, sorting, info arrays and same-step autoresets included. Compares the
vectorised IntersectionVecEnv (numba kernel and pure numpy backends) with the per-environment
Python reference (tram.sim.reference) in the same process; median of several repeats.

    python bench/bench_env.py [--sizes 1 256 4096] [--repeats 5] [--dt-physics 0.25]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from tram.sim import IntersectionParams, IntersectionVecEnv, ReferenceVecEnv  # noqa: E402
from tram.sim.core import resolve_backend  # noqa: E402


def actions_for(E: int, n: int, seed: int = 0) -> np.ndarray:
    """A fixed mix of take way (65 %) and yield (35 %) so every outcome occurs."""
    return (np.random.default_rng(seed).random((n, E)) < 0.35).astype(np.int64)


def time_env(env, E: int, seconds: float, repeats: int) -> float:
    """Median env steps/s over `repeats` runs of about `seconds` each (same action sequence)."""
    env.reset()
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 256, 4096])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=0.5, help="approximate duration of one repeat")
    ap.add_argument("--dt-physics", type=float, default=None)
    args = ap.parse_args()
    prm = IntersectionParams() if args.dt_physics is None else IntersectionParams(dt_physics=args.dt_physics)
    backends = ["numpy"] + (["numba"] if resolve_backend("auto") == "numba" else [])
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.processor() or platform.machine()}")
    print(f"dt_decision {prm.dt_decision} s, dt_physics {prm.dt_physics} s ({prm.n_substeps} substeps), "
          f"n_cars {prm.n_cars}, single thread, median of {args.repeats}")
    print(f"{'E':>6} {'reference':>12} " + " ".join(f"{b:>12}" for b in backends) + "   ratio(best/ref)")
    for E in args.sizes:
        ref = time_env(ReferenceVecEnv(prm, E, seed=0), E, args.seconds, args.repeats)
        rates = [time_env(IntersectionVecEnv(prm, E, seed=0, backend=b), E, args.seconds, args.repeats)
                 for b in backends]
        print(f"{E:>6} {ref:>12,.0f} " + " ".join(f"{r:>12,.0f}" for r in rates) + f"   {max(rates) / ref:8.1f}x")


if __name__ == "__main__":
    main()
