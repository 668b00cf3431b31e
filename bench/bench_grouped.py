"""Benchmark one learner over a member axis against single networks, on one core.

    OMP_NUM_THREADS=1 python bench/bench_grouped.py [--repeats 7] [--seconds 0.5] [--compile]

1. gradient steps/s at batch 128 (Paper D network, synthetic replay, sampling included): a
   single network, and groups of 5 and 10 seeds (member-steps/s = K x group steps/s), with the
   ratio to the single network;
2. one gradient step of Paper C's ensemble RPF (K = 10, beta = 1, p_add = 0.5, batch 32,
   bootstrap replay) as one module, beside a loop over 10 separate networks (each its own
   trainable + prior network, learner and Adam);
3. with --compile: the same steps with the online and target networks under torch.compile,
   beside eager.
The contenders of each comparison are timed in interleaved blocks (A B C A B C ...), so load
from other processes hits them alike; every rate is the median over the repeats.
The single network is the learner's default path (gradient by hand, `FlatAdam`: ~2x the
autograd step), so the group ratios are against that faster baseline: with load average ~12
on 2 cores they read 1.81-1.84x at K = 5 and 2.08x at K = 10 (against the autograd single
step they were 2.18-2.42x and 2.55-2.76x); the group step itself is close to arithmetic-bound.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tram.agents.dqn import (
    DQNConfig,
    DQNLearner,
    ReplayBatch,
    ReplayBuffer,
    build_network,
)
from tram.agents.grouped import (
    BootstrapReplay,
    RandomizedPrior,
    RPFConfig,
    build_ensemble,
    build_group,
    member,
    paper_c_config,
)

EGO, CARS = 4, 4
Step = Callable[[], None]


def _fill(add, n: int, dim: int, rng: np.random.Generator, lead: tuple[int, ...] = ()) -> None:
    add(
        rng.normal(size=lead + (n, dim)).astype(np.float32),
        rng.integers(0, 2, lead + (n,)),
        rng.normal(size=lead + (n,)).astype(np.float32),
        rng.normal(size=lead + (n, dim)).astype(np.float32),
        (rng.random(lead + (n,)) < 0.1).astype(np.float32),
    )


def interleaved_rates(steps: dict[str, Step], repeats: int, seconds: float) -> dict[str, float]:
    """Median calls/s of each step, timed in interleaved blocks of about `seconds` each."""
    sizes = {}
    for name, step in steps.items():  # warm up, then size each block to about `seconds`
        t = time.perf_counter()
        n = 0
        while time.perf_counter() - t < 0.2 or n < 10:
            step()
            n += 1
        sizes[name] = max(1, int(n / (time.perf_counter() - t) * seconds))
    rates: dict[str, list[float]] = {name: [] for name in steps}
    for _ in range(repeats):
        for name, step in steps.items():
            t = time.perf_counter()
            for _ in range(sizes[name]):
                step()
            rates[name].append(sizes[name] / (time.perf_counter() - t))
    return {name: statistics.median(r) for name, r in rates.items()}


def _compiled(learner: DQNLearner) -> DQNLearner:
    learner.online = torch.compile(learner.online, dynamic=False)
    learner.target = torch.compile(learner.target, dynamic=False)
    return learner


def seed_group_step(cfg: DQNConfig, feats: int, K: int | None, compile_: bool = False) -> Step:
    """One gradient step of K seeds (K=None: the single network) at cfg.batch_size."""
    rng = np.random.default_rng(0)
    dim = EGO + CARS * feats
    make = lambda: build_network(cfg, EGO, feats, CARS)
    learner = DQNLearner(cfg, make() if K is None else build_group(make, range(K)))
    if compile_:
        _compiled(learner)
    buf = ReplayBuffer(cfg.replay_size, dim, members=K)
    _fill(buf.add_batch, cfg.replay_size, dim, rng, () if K is None else (K,))
    return lambda: learner.update(buf.sample(cfg.batch_size, rng))


def ensemble_steps(compile_: bool = False) -> tuple[Step, Step]:
    """(one module, loop over 10 networks): a gradient step of Paper C's K = 10 ensemble."""
    cfg, rpf = paper_c_config(replay_size=20_000), RPFConfig()
    feats = 6
    dim = EGO + CARS * feats
    rng = np.random.default_rng(0)
    buf = BootstrapReplay(cfg.replay_size, dim, rpf.members, rpf.p_add)
    _fill(lambda *a: buf.add_batch(*a, rng=rng), cfg.replay_size, dim, rng)
    ensemble = build_ensemble(cfg, rpf, 0, EGO, feats, CARS)
    grouped = DQNLearner(cfg, ensemble)
    beta = rpf.prior_scale
    separate = [
        RandomizedPrior(member(ensemble.trainable, k), member(ensemble.prior, k), beta)
        for k in range(rpf.members)
    ]
    loop = [DQNLearner(cfg, net) for net in separate]
    if compile_:  # the loop stays eager: ten compiled copies would hit dynamo's recompile limit
        _compiled(grouped)

    def loop_step() -> None:
        b = buf.sample(cfg.batch_size, rng)  # the same (K, B) draw, one member's rows each
        for k, learner in enumerate(loop):
            learner.update(
                ReplayBatch(b.obs[k], b.action[k], b.reward[k], b.next_obs[k], b.terminated[k])
            )

    return (lambda: grouped.update(buf.sample(cfg.batch_size, rng))), loop_step


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=0.5, help="length of one timed block")
    ap.add_argument("--compile", action="store_true", help="also time under torch.compile")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
        f"median of {args.repeats} interleaved blocks"
    )
    cfg = DQNConfig(replay_size=20_000)
    for feats, obs in ((2, "observed"), (4, "oracle")):
        steps = {K: seed_group_step(cfg, feats, K) for K in (None, 5, 10)}
        r = interleaved_rates(steps, args.repeats, args.seconds)
        print(f"Paper D net ({obs}), batch 128: single {r[None]:7.0f} grad steps/s")
        for K in (5, 10):
            print(
                f"  group of {K:2d}: {r[K]:7.0f} group steps/s = {K * r[K]:7.0f} "
                f"member-steps/s, {K * r[K] / r[None]:4.2f}x the single network"
            )
    one, loop = ensemble_steps()
    r = interleaved_rates({"one": one, "loop": loop}, args.repeats, args.seconds)
    print(
        f"Paper C ensemble RPF K=10, batch 32: one module {r['one']:6.0f} steps/s, "
        f"loop over 10 networks {r['loop']:6.1f} steps/s: {r['one'] / r['loop']:4.1f}x"
    )
    if not args.compile:
        return
    for K in (None, 10):
        steps = {"eager": seed_group_step(cfg, 2, K), "compiled": seed_group_step(cfg, 2, K, True)}
        r = interleaved_rates(steps, args.repeats, args.seconds)
        name = "single" if K is None else f"group of {K}"
        print(
            f"torch.compile, {name}: {r['compiled']:6.0f} vs eager {r['eager']:6.0f} steps/s: "
            f"{r['compiled'] / r['eager']:4.2f}x"
        )
    steps = {"eager": ensemble_steps()[0], "compiled": ensemble_steps(compile_=True)[0]}
    r = interleaved_rates(steps, args.repeats, args.seconds)
    print(
        f"torch.compile, ensemble K=10: {r['compiled']:6.0f} vs eager {r['eager']:6.0f} "
        f"steps/s: {r['compiled'] / r['eager']:4.2f}x"
    )


if __name__ == "__main__":
    main()
