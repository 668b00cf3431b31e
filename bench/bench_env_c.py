"""Throughput of the Paper C intersection simulator: env steps per second on one thread.

One env step = one decision step (4 Hz: 6 or 7 physics steps of 0.04 s) of one environment,
observation, masks, info arrays and same-step autoresets included. Compares the vectorised
PaperCVecEnv (numba kernel and pure numpy backends) with the per-environment Python reference
(tram.sim.paper_c.reference) in the same process; median of several repeats.

    python bench/bench_env_c.py [--sizes 1 256 4096] [--repeats 5] [--seconds 0.5]
"""

from __future__ import annotations

import envbench  # first: pins every thread pool to one thread before numpy loads
import numpy as np

from tram.sim.paper_c import PaperCParams, PaperCReferenceVecEnv, PaperCVecEnv


def actions_for(E: int, n: int, seed: int = 0) -> np.ndarray:
    """A fixed mix: take way 50 %, give way 25 %, follow car 1 (always present) 25 %."""
    u = np.random.default_rng(seed).random((n, E))
    return np.where(u < 0.5, 0, np.where(u < 0.75, 1, 2)).astype(np.int64)


def main() -> None:
    args = envbench.parser(__doc__).parse_args()
    prm = PaperCParams()
    envbench.compare(
        f"dt_physics {prm.dt_physics} s, substep pattern {prm.substep_pattern}, "
        f"N {prm.n_cars_min}-{prm.n_cars_max}",
        "tram.sim.paper_c.kernel_numba",
        lambda E: PaperCReferenceVecEnv(prm, E, seed=0),
        lambda E, b: PaperCVecEnv(prm, E, seed=0, backend=b),
        actions_for,
        args,
    )


if __name__ == "__main__":
    main()
