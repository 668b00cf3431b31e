"""Benchmark the Paper D particle filter on one core.

    OMP_NUM_THREADS=1 python bench/bench_belief.py [--repeats 5] [--steps 10]

Belief updates per second (one update = one environment's full N-car step of Algorithm 4 with
M = 100 particles, counter-based noise drawing included) at E = 1, 64, 1024 for the numba kernel and the numpy
path, beside the per-particle Python loop of tram/belief/reference.py timed in the same run.
Observations come from a recorded rollout of the simulator, so every update does real work
(association, new cars, resampling). Prints medians over repeats.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from tram.belief import FilterParams, ParticleFilter, associate, draw_noise  # noqa: E402
from tram.belief.reference import update_reference  # noqa: E402
from tram.sim import rng as crng  # noqa: E402
from tram.sim.observation import split_observation  # noqa: E402
from tram.sim.vector_env import IntersectionVecEnv  # noqa: E402


def record(E: int, steps: int, seed: int = 0):
    """(ego, cars, car_id, car_mask) of `steps` decision steps of E environments (random actions)."""
    env = IntersectionVecEnv(None, E, seed=seed)
    obs, info = env.reset()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps + 1):
        ego, cars = split_observation(obs, env.layout)
        out.append((ego.astype(np.float64), cars.astype(np.float64), info["car_id"].copy(), info["car_mask"].copy()))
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
        t = time.perf_counter()
        for ego_t, cars_t, ids_t, mask_t in seq[1:]:
            pf.update(cars_t, ids_t, mask_t, ego_t)
        rates.append(E * (len(seq) - 1) / (time.perf_counter() - t))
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
        t = time.perf_counter()
        for step, (ego_t, cars_t, ids_t, mask_t) in enumerate(seq[1 : 1 + max_updates], start=1):
            _, _, new = associate(s.ids, ids_t, mask_t)
            noise = draw_noise(keys, np.full(E, step), s.present, new, prm.n_particles)
            s = update_reference(s, cars_t[..., 0], cars_t[..., 1], ids_t, mask_t, ego_t[:, 1] <= prm.zone_exit,
                                 noise, prm)
            n += E
        rates.append(n / (time.perf_counter() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10, help="recorded decision steps per repeat")
    ap.add_argument("--envs", type=int, nargs="*", default=[1, 64, 1024])
    args = ap.parse_args()
    try:
        from tram.belief import kernel_numba  # noqa: F401

        backends = ["numba", "numpy"]
    except ImportError:
        backends = ["numpy"]
    print(f"particle filter, M = 100, N = 4, single thread; median of {args.repeats} repeats; updates/s")
    print(f"{'E':>6} " + " ".join(f"{b:>12}" for b in backends) + f" {'loop (ref)':>12} {'best/loop':>10}")
    for E in args.envs:
        seq = record(E, args.steps)
        rates = {b: rate_filter(b, seq, E, args.repeats) for b in backends}
        k = min(E, 4)  # the loop is slow; its rate per env does not depend on E
        ref = rate_reference([tuple(a[:k] for a in step) for step in seq], k, max(1, args.repeats // 2))
        best = max(rates.values())
        print(f"{E:>6} " + " ".join(f"{rates[b]:>12,.0f}" for b in backends) + f" {ref:>12,.0f} {best / ref:>9.0f}x",
              flush=True)


if __name__ == "__main__":
    main()
