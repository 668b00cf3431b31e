"""Benchmark the Paper D particle filter on one core.

    OMP_NUM_THREADS=1 python bench/bench_belief.py [--repeats 5] [--steps 10]

Belief updates per second (one update = one environment's full N-car step of Algorithm 4 with
M = 100 particles, counter-based noise drawing included) at E = 1, 64, 1024 for the numba kernel and the numpy
path, beside the per-particle Python loop of tram/belief/reference.py timed in the same run.
Observations come from a recorded rollout of the simulator, so every update does real work
(association, new cars, resampling). Prints medians over repeats of this process's CPU time
(the machine is shared; wall-clock rates with --wall), the ratios, and at E = 1024 the
issue-10 target of 100,000 updates/s per core.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from tram.belief import FilterParams, ParticleFilter, associate, draw_noise
from tram.belief.reference import update_reference
from tram.sim import rng as crng
from tram.sim.layout import split_observation
from tram.sim.paper_d.vector_env import IntersectionVecEnv

TARGET = 100_000  # belief updates/s per core at E = 1024 (issue 10)
clock: Callable[[], float] = time.process_time


def record(E: int, steps: int, seed: int = 0):
    """(ego, cars, car_id, car_mask) of `steps` decision steps of E environments (random actions)."""
    env = IntersectionVecEnv(None, E, seed=seed)
    obs, info = env.reset()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps + 1):
        ego, cars = split_observation(obs, env.layout)
        out.append(
            (
                ego.astype(np.float64),
                cars.astype(np.float64),
                info["car_id"].copy(),
                info["car_mask"].copy(),
            )
        )
        obs, _, _, _, info = env.step(rng.integers(0, 2, E))
    return out


def rate_filter(backend: str, seq, E: int, repeats: int) -> float:
    pf = ParticleFilter(FilterParams(backend=backend), E, 4, seed=0)
    ego, cars, ids, mask = seq[0]
    pf.update(cars, ids, mask, ego)  # compile / warm up
    rates = []
    for _ in range(repeats):
        pf.reset()
        pf.update(cars, ids, mask, ego)
        t = clock()
        for ego_t, cars_t, ids_t, mask_t in seq[1:]:
            pf.update(cars_t, ids_t, mask_t, ego_t)
        rates.append(E * (len(seq) - 1) / (clock() - t))
    return statistics.median(rates)


def rate_reference(seq, E: int, repeats: int, max_updates: int = 6) -> float:
    prm = FilterParams(backend="numpy")
    keys = crng.episode_key(0, np.arange(E))
    rates = []
    for _ in range(repeats):
        pf = ParticleFilter(prm, E, 4, seed=0)
        ego, cars, ids, mask = seq[0]
        pf.update(cars, ids, mask, ego)
        s = pf.state
        n = 0
        t = clock()
        for step, (ego_t, cars_t, ids_t, mask_t) in enumerate(seq[1 : 1 + max_updates], start=1):
            _, _, new = associate(s.ids, ids_t, mask_t)
            noise = draw_noise(keys, np.full(E, step), s.present, new, prm.n_particles)
            s = update_reference(
                s,
                cars_t[..., 0],
                cars_t[..., 1],
                ids_t,
                mask_t,
                ego_t[:, 1] <= prm.zone_exit,
                noise,
                prm,
            )
            n += E
        rates.append(n / (clock() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10, help="recorded decision steps per repeat")
    ap.add_argument("--envs", type=int, nargs="*", default=[1, 64, 1024])
    ap.add_argument("--wall", action="store_true", help="wall-clock instead of CPU time")
    args = ap.parse_args()
    global clock
    if args.wall:
        clock = time.perf_counter
    try:
        from tram.belief import kernel_numba  # noqa: F401

        backends = ["numba", "numpy"]
    except ImportError:
        backends = ["numpy"]
    kind = "wall-clock" if args.wall else "CPU-time"
    print(
        f"particle filter, M = 100, N = 4, single thread; median of {args.repeats} repeats; {kind} updates/s"
    )
    ratio = f" {'numba/numpy':>11}" if len(backends) == 2 else ""
    print(
        f"{'E':>6} "
        + " ".join(f"{b:>12}" for b in backends)
        + f" {'loop (ref)':>12} {'best/loop':>10}"
        + ratio
    )
    for E in args.envs:
        seq = record(E, args.steps)
        rates = {b: rate_filter(b, seq, E, args.repeats) for b in backends}
        k = min(E, 4)  # the loop is slow; its rate per env does not depend on E
        ref = rate_reference(
            [tuple(a[:k] for a in step) for step in seq], k, max(1, args.repeats // 2)
        )
        best = max(rates.values())
        line = (
            f"{E:>6} "
            + " ".join(f"{rates[b]:>12,.0f}" for b in backends)
            + f" {ref:>12,.0f} {best / ref:>9.0f}x"
        )
        if ratio:
            line += f" {rates['numba'] / rates['numpy']:>10.1f}x"
        print(line, flush=True)
        if E == 1024:
            print(
                f"  E = 1024: {best:,.0f} updates/s per core against the target {TARGET:,}: "
                f"{'met' if best >= TARGET else f'{best / TARGET:.0%} of it'}"
            )


if __name__ == "__main__":
    main()
