"""Throughput of the STG intersection simulator (Paper A): env steps per second on one thread.

One env step = one decision step (0.2 s: 4 physics steps of 0.05 s, the sliding-mode
controller of every vehicle in each) of one environment, the observation with ego's six
predicted accelerations, masks, info arrays and same-step autoresets included. Compares the
vectorised STGVecEnv (numpy) with the per-environment Python reference
(tram.sim.stg.reference) in the same process, and, at the largest E, with Paper C's and
Paper D's simulators (their default backend) in the same process; median of several repeats.

    python bench/bench_env_stg.py [--sizes 1 256 4096] [--repeats 5] [--seconds 0.5]
                                  [--crossings 1] [--no-others]
"""

from __future__ import annotations

import statistics

import envbench  # first: pins every thread pool to one thread before numpy loads
import numpy as np

from tram.sim.stg import STGParams, STGReferenceVecEnv, STGVecEnv


def actions_for(E: int, n: int, seed: int = 0) -> np.ndarray:
    """A fixed mix: keep set speed 40 %, stop 30 %, keep distance to car 1 (always there at
    the start) 20 %, to car 2-4 (often absent: invalid) 10 %."""
    u = np.random.default_rng(seed).random((n, E))
    follow_other = 3 + (u * 1e4).astype(np.int64) % 3
    return np.where(u < 0.4, 0, np.where(u < 0.7, 1, np.where(u < 0.9, 2, follow_other)))


def others(E: int, args) -> None:
    """STG beside Paper C's and Paper D's simulators at E, same process, their default
    backend; the contenders' repeats alternate, so a change in the machine's load meets all."""
    from bench_env import actions_for as d_actions
    from bench_env_c import actions_for as c_actions

    from tram.sim import IntersectionParams, IntersectionVecEnv
    from tram.sim.paper_c import PaperCParams, PaperCVecEnv

    contenders = {
        "STG": (STGVecEnv(_params(args), E, seed=0), actions_for),
        "Paper C": (PaperCVecEnv(PaperCParams(), E, seed=0), c_actions),
        "Paper D": (IntersectionVecEnv(IntersectionParams(), E, seed=0), d_actions),
    }
    rates: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(args.repeats):
        for name, (env, acts) in contenders.items():
            rates[name].append(envbench.time_env(env, acts, E, args.seconds, 1))
    med = {name: statistics.median(r) for name, r in rates.items()}
    for name in ("Paper C", "Paper D"):
        backend = contenders[name][0].backend
        print(
            f"E={E}: STG {med['STG']:,.0f} steps/s, {name} ({backend}) {med[name]:,.0f} "
            f"steps/s, ratio STG/{name} {med['STG'] / med[name]:.2f}x"
        )


def _params(args) -> STGParams:
    return STGParams(crossings=args.crossings)


def main() -> None:
    ap = envbench.parser(__doc__)
    ap.add_argument("--crossings", type=int, default=1, choices=(1, 2))
    ap.add_argument("--no-others", action="store_true", help="skip Paper C's and D's rates")
    args = ap.parse_args()
    prm = _params(args)
    envbench.compare(
        f"STG, {prm.crossings} crossing(s), dt_physics {prm.dt_physics} s x {prm.substeps} "
        f"substeps, N {prm.n_cars_min}-{prm.n_cars_max}",
        "tram.sim.stg.kernel_numba",  # no such module: the STG simulator is numpy only
        lambda E: STGReferenceVecEnv(prm, E, seed=0),
        lambda E, b: STGVecEnv(prm, E, seed=0, backend=b),
        actions_for,
        args,
    )
    if not args.no_others:
        others(max(args.sizes), args)


if __name__ == "__main__":
    main()
