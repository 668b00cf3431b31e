"""Benchmark one learner over a member axis against single networks, on one core.

    OMP_NUM_THREADS=1 python bench/bench_grouped.py [--repeats 5] [--steps 300] [--compile]

1. gradient steps/s at batch 128 (Paper D network, synthetic replay): a single network, and
   groups of 5 and 10 seeds (member-steps/s = K x group steps/s), with the ratio to the single;
2. one gradient step of Paper C's ensemble RPF (K = 10, beta = 1, p_add = 0.5, batch 32,
   bootstrap replay) as one module, beside a loop over 10 separate networks (each its own
   trainable + prior network, learner and Adam), timed in the same run;
3. with --compile: the same steps with the online and target networks under torch.compile
   (the loop baseline of 2 stays eager).
Every number is the median over repeats; ratios are within this run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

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


def _fill(add, n: int, dim: int, rng: np.random.Generator, lead: tuple[int, ...] = ()) -> None:
    add(rng.normal(size=lead + (n, dim)).astype(np.float32), rng.integers(0, 2, lead + (n,)),
        rng.normal(size=lead + (n,)).astype(np.float32),
        rng.normal(size=lead + (n, dim)).astype(np.float32),
        (rng.random(lead + (n,)) < 0.1).astype(np.float32))


def _rate(step, n_steps: int, repeats: int, warmup: int = 30) -> float:
    """Median steps/s of `step()` over `repeats` timed blocks of n_steps."""
    for _ in range(warmup):
        step()
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n_steps):
            step()
        rates.append(n_steps / (time.perf_counter() - t))
    return statistics.median(rates)


def _compiled(learner: DQNLearner) -> DQNLearner:
    learner.online = torch.compile(learner.online, dynamic=False)
    learner.target = torch.compile(learner.target, dynamic=False)
    return learner


def seed_group_rate(cfg: DQNConfig, feats: int, K: int | None, n_steps: int, repeats: int,
                    compile_: bool = False) -> float:
    """Group steps/s of K seeds (K=None: the single network) at cfg.batch_size."""
    rng = np.random.default_rng(0)
    dim = EGO + CARS * feats
    make = lambda: build_network(cfg, EGO, feats, CARS)
    learner = DQNLearner(cfg, make() if K is None else build_group(make, range(K)))
    if compile_:
        _compiled(learner)
    buf = ReplayBuffer(cfg.replay_size, dim, members=K)
    _fill(buf.add_batch, cfg.replay_size, dim, rng, () if K is None else (K,))
    return _rate(lambda: learner.update(buf.sample(cfg.batch_size, rng)), n_steps, repeats)


def ensemble_rates(n_steps: int, repeats: int, compile_: bool = False) -> tuple[float, float]:
    """(one-module steps/s, loop-over-10 steps/s) for Paper C's K = 10 ensemble at batch 32."""
    cfg, rpf = paper_c_config(replay_size=20_000), RPFConfig()
    feats = 6
    dim = EGO + CARS * feats
    rng = np.random.default_rng(0)
    buf = BootstrapReplay(cfg.replay_size, dim, rpf.members, rpf.p_add)
    _fill(lambda *a: buf.add_batch(*a, rng=rng), cfg.replay_size, dim, rng)
    ensemble = build_ensemble(cfg, rpf, 0, EGO, feats, CARS)
    grouped = DQNLearner(cfg, ensemble)
    beta = rpf.prior_scale
    separate = [RandomizedPrior(member(ensemble.trainable, k), member(ensemble.prior, k), beta)
                for k in range(rpf.members)]
    loop = [DQNLearner(cfg, net) for net in separate]
    if compile_:  # the loop stays eager: ten compiled copies would hit dynamo's recompile limit
        _compiled(grouped)

    def loop_step() -> None:
        b = buf.sample(cfg.batch_size, rng)  # the same (K, B) draw, one member's rows each
        for k, learner in enumerate(loop):
            learner.update(ReplayBatch(b.obs[k], b.action[k], b.reward[k], b.next_obs[k],
                                       b.terminated[k]))

    one = _rate(lambda: grouped.update(buf.sample(cfg.batch_size, rng)), n_steps, repeats)
    many = _rate(loop_step, max(1, n_steps // 5), repeats, warmup=10)
    return one, many


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300, help="gradient steps per timed block")
    ap.add_argument("--compile", action="store_true", help="also time under torch.compile")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, median of {args.repeats}")
    cfg = DQNConfig(replay_size=20_000)
    blocks = lambda K: max(1, args.steps // (K or 1) * 2)  # shorter timed blocks for groups
    for feats, obs in ((2, "observed"), (4, "oracle")):
        single = seed_group_rate(cfg, feats, None, args.steps, args.repeats)
        print(f"Paper D net ({obs}), batch 128: single {single:7.0f} grad steps/s")
        for K in (5, 10):
            group = seed_group_rate(cfg, feats, K, blocks(K), args.repeats)
            print(f"  group of {K:2d}: {group:7.0f} group steps/s = {K * group:7.0f} "
                  f"member-steps/s, {K * group / single:4.2f}x the single network")
    one, many = ensemble_rates(args.steps, args.repeats)
    print(f"Paper C ensemble RPF K=10, batch 32: one module {one:6.0f} steps/s, "
          f"loop over 10 networks {many:6.1f} steps/s: {one / many:4.1f}x")
    if not args.compile:
        return
    import torch._dynamo as dynamo

    for K in (None, 10):
        eager = seed_group_rate(cfg, 2, K, blocks(K), args.repeats)
        dynamo.reset()
        compiled = seed_group_rate(cfg, 2, K, blocks(K), args.repeats, compile_=True)
        name = "single" if K is None else f"group of {K}"
        print(f"torch.compile, {name}: {compiled:6.0f} vs eager {eager:6.0f} steps/s: "
              f"{compiled / eager:4.2f}x")
    dynamo.reset()
    compiled, _ = ensemble_rates(args.steps, args.repeats, compile_=True)
    eager, _ = ensemble_rates(args.steps, args.repeats)
    print(f"torch.compile, ensemble K=10: {compiled:6.0f} vs eager {eager:6.0f} steps/s: "
          f"{compiled / eager:4.2f}x")


if __name__ == "__main__":
    main()
