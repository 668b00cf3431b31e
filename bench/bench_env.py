"""Throughput of the Paper D intersection simulator: env steps per second on one thread.

One env step = one decision step (dt_decision = 2 s) of one environment, all physics substeps,
observation noise, sorting, info arrays and same-step autoresets included. Compares the
vectorised IntersectionVecEnv (numba kernel and pure numpy backends) with the per-environment
Python reference (tram.sim.paper_d.reference) in the same process; median of several repeats.

    python bench/bench_env.py [--sizes 1 256 4096] [--repeats 5] [--seconds 0.5]
                              [--dt-physics 0.25]
"""

from __future__ import annotations

import envbench  # first: pins every thread pool to one thread before numpy loads
import numpy as np

from tram.sim import IntersectionParams, IntersectionVecEnv, ReferenceVecEnv


def actions_for(E: int, n: int, seed: int = 0) -> np.ndarray:
    """A fixed mix of take way (65 %) and yield (35 %) so every outcome occurs."""
    return (np.random.default_rng(seed).random((n, E)) < 0.35).astype(np.int64)


def main() -> None:
    ap = envbench.parser(__doc__)
    ap.add_argument("--dt-physics", type=float, default=None)
    args = ap.parse_args()
    dt = {} if args.dt_physics is None else {"dt_physics": args.dt_physics}
    prm = IntersectionParams(**dt)
    envbench.compare(
        f"dt_decision {prm.dt_decision} s, dt_physics {prm.dt_physics} s "
        f"({prm.n_substeps} substeps), n_cars {prm.n_cars}",
        "tram.sim.paper_d.kernel_numba",
        lambda E: ReferenceVecEnv(prm, E, seed=0),
        lambda E, b: IntersectionVecEnv(prm, E, seed=0, backend=b),
        actions_for,
        args,
    )


if __name__ == "__main__":
    main()
