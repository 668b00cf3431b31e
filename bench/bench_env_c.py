"""Throughput of the Paper C intersection simulator: env steps per second on one thread.

One env step = one decision step (4 Hz: 6 or 7 physics steps of 0.04 s) of one environment,
observation, masks, info arrays and same-step autoresets included. Compares the vectorised
PaperCVecEnv (numba kernel and pure numpy backends) with the per-environment Python reference
(tram.sim.paper_c.reference) in the same process; median of several repeats. Single thread:
the simulator does no BLAS work, numpy runs its elementwise loops on one core.

    python bench/bench_env_c.py [--sizes 1 256 4096] [--repeats 5] [--seconds 0.5]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from tram.sim.core import resolve_backend
from tram.sim.paper_c import PaperCParams, PaperCReferenceVecEnv, PaperCVecEnv


def actions_for(E: int, n: int, seed: int = 0) -> np.ndarray:
    """A fixed mix: take way 50 %, give way 25 %, follow car 1 (always present) 25 %."""
    u = np.random.default_rng(seed).random((n, E))
    return np.where(u < 0.5, 0, np.where(u < 0.75, 1, 2)).astype(np.int64)


def time_env(env, E: int, seconds: float, repeats: int) -> float:
    """Median env steps/s over `repeats` runs of about `seconds` each (same action sequence)."""
    env.reset(seed=0)
    t0 = time.perf_counter()
    env.step(actions_for(E, 1)[0])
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
    args = ap.parse_args()
    prm = PaperCParams()
    numba_ok = resolve_backend("auto", kernel="tram.sim.paper_c.kernel_numba") == "numba"
    backends = ["numpy"] + (["numba"] if numba_ok else [])
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.processor() or platform.machine()}")
    print(f"dt_physics {prm.dt_physics} s, substep pattern {prm.substep_pattern}, "
          f"N {prm.n_cars_min}-{prm.n_cars_max}, single thread, median of {args.repeats}")
    print(f"{'E':>6} {'reference':>12} " + " ".join(f"{b:>12}" for b in backends)
          + "   ratio(each/ref)")
    for E in args.sizes:
        ref = time_env(PaperCReferenceVecEnv(prm, E, seed=0), E, args.seconds, args.repeats)
        rates = [time_env(PaperCVecEnv(prm, E, seed=0, backend=b), E, args.seconds, args.repeats)
                 for b in backends]
        print(f"{E:>6} {ref:>12,.0f} " + " ".join(f"{r:>12,.0f}" for r in rates) + "   "
              + " ".join(f"{r / ref:6.1f}x" for r in rates))


if __name__ == "__main__":
    main()
