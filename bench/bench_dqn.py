"""Benchmark the DQN learner on one core.

    OMP_NUM_THREADS=1 python bench/bench_dqn.py [--repeats 5] [--train-steps 20000]

1. gradient steps/s at batch 128 (synthetic replay, Paper D network, observed and oracle widths);
2. training throughput on the real environment (env steps/s, grad steps/s) with the
   simulate / act / learn split, if tram.sim.paper_d.vector_env is importable;
3. wall time until the Oracle DQN's greedy evaluation first reaches a goal rate (default the
   paper's 84.5 %, Table 3) with collisions at most the paper's 1.05 %.
Prints medians over repeats (gradient steps per CPU second of this process: the machine is
shared), each rate beside its ratio to the first row of its part (the Paper D default network;
one gradient step per env step), timed in the same process; then the default update against
the one before issue 10 (autograd and torch's Adam: `reference_learner`) in interleaved pairs.
The default network's update runs its gradient by hand (CarSetNet.backward_cached) with
`FlatAdam`; dueling, dropout and max pooling keep autograd.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBuffer, build_network


def reference_learner(cfg: DQNConfig, net) -> DQNLearner:
    """The update before issue 10's single-network work: autograd and torch's fused Adam."""
    learner = DQNLearner(cfg, net)
    learner.manual_backward = False
    learner.optimizer = torch.optim.Adam(learner.params, lr=cfg.learning_rate, fused=True)
    for p in learner.params:
        p.grad = None
    return learner


def grad_steps_per_s(
    cfg: DQNConfig,
    car_features: int,
    n_steps: int,
    repeats: int,
    warmup: int = 200,
    reference: bool = False,
) -> float:
    """Median gradient steps per CPU second (this process's time: the machine is shared)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    dim = 4 + 4 * car_features
    net = build_network(cfg, 4, car_features, 4)
    learner = reference_learner(cfg, net) if reference else DQNLearner(cfg, net)
    buf = ReplayBuffer(cfg.replay_size, dim)
    n = cfg.replay_size
    buf.add_batch(
        rng.normal(size=(n, dim)).astype(np.float32),
        rng.integers(0, 2, n),
        rng.normal(size=n),
        rng.normal(size=(n, dim)).astype(np.float32),
        rng.random(n) < 0.1,
    )
    for _ in range(warmup):
        learner.update(buf.sample(cfg.batch_size, rng))
    rates = []
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(n_steps):
            learner.update(buf.sample(cfg.batch_size, rng))
        rates.append(n_steps / (time.process_time() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--grad-steps", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=200, help="gradient steps before timing")
    ap.add_argument("--train-steps", type=int, default=20_000)
    ap.add_argument("--goal-rate", type=float, default=0.845)
    ap.add_argument("--max-collision-rate", type=float, default=0.0105)
    ap.add_argument("--goal-budget", type=int, default=60_000, help="env steps at most")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, batch 128")
    variants = {
        "paper-D default (double, MSE)": DQNConfig(),
        "dueling + huber": DQNConfig(dueling=True, huber=True),
        "dropout 0.2": DQNConfig(dropout=0.2),
        "max-pool over cars": DQNConfig(car_reduce="max"),
    }
    base: dict[str, float] = {}
    for name, cfg in variants.items():
        for feats, obs in ((2, "observed"), (4, "oracle")):
            r = grad_steps_per_s(cfg, feats, args.grad_steps, args.repeats, args.warmup)
            base.setdefault(obs, r)
            print(f"grad steps/s  {name:32s} {obs:8s}: {r:8.0f}  {r / base[obs]:5.2f}x default")
    # the default against the update before issue 10, in interleaved pairs (load hits both alike)
    now, ref = [], []
    for _ in range(args.repeats):
        now.append(grad_steps_per_s(DQNConfig(), 2, args.grad_steps, 1, args.warmup))
        ref.append(grad_steps_per_s(DQNConfig(), 2, args.grad_steps, 1, args.warmup, True))
    r, r0 = statistics.median(now), statistics.median(ref)
    print(
        f"paper-D default, observed: {r:.0f} grad steps/s (by hand + FlatAdam) vs {r0:.0f} "
        f"(autograd + torch Adam): {r / r0:.2f}x; target >= 1,500: "
        f"{'met' if r >= 1500 else 'not met'}"
    )

    try:
        from tram.sim.paper_d.params import IntersectionParams
    except ImportError:
        print("tram.sim not available: skipping training throughput")
        return
    from tram.agents.dqn.train import train
    from tram.contract.envs import env_kinds

    paper_d = env_kinds()["paperD"]
    params = paper_d.resolve(IntersectionParams().to_dict())  # as a sweep hands them to train

    base_env = None
    for ratio in (1.0, 0.25):
        cfg = DQNConfig(
            grad_steps_per_env_step=ratio, eval_every=10**12, eval_episodes=20, eval_batch=20
        )
        rows = []
        for rep in range(max(1, args.repeats // 2)):
            with tempfile.TemporaryDirectory() as d:
                res = train(
                    cfg,
                    paper_d,
                    params,
                    seed=rep,
                    observation="observed",
                    total_env_steps=args.train_steps,
                    checkpoint_path=f"{d}/b.pt",
                )
            loop = sum(res.timing[k] for k in ("simulate", "act", "learn", "store"))
            rows.append((res.env_steps / loop, res.grad_steps / loop, res.timing))
        env_rate = statistics.median(r[0] for r in rows)
        grad_rate = statistics.median(r[1] for r in rows)
        base_env = base_env or env_rate
        split = {
            k: statistics.median(r[2][k] for r in rows)
            for k in ("simulate", "act", "learn", "store")
        }
        total = sum(split.values())
        print(
            f"train (num_envs={cfg.num_envs}, grad/env step {ratio}): {env_rate:8.0f} env "
            f"steps/s ({env_rate / base_env:4.2f}x grad/env 1), {grad_rate:6.0f} grad steps/s; "
            "split " + ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in split.items())
        )

    # --- 3. wall time to a given evaluation goal rate (Oracle DQN, Table 2 defaults) ---------
    cfg = DQNConfig(eval_every=5_000, eval_episodes=200, eps_decay_steps=30_000)
    with tempfile.TemporaryDirectory() as d:
        res = train(
            cfg,
            paper_d,
            params,
            seed=0,
            observation="oracle",
            total_env_steps=args.goal_budget,
            checkpoint_path=f"{d}/g.pt",
        )
    by_step: dict[int, dict[str, float]] = {}
    for step, name, value in res.metrics:
        by_step.setdefault(step, {})[name] = value
    hit = next(
        (
            s
            for s in sorted(by_step)
            if by_step[s].get("goal_rate", 0) >= args.goal_rate
            and by_step[s].get("collision_rate", 1) <= args.max_collision_rate
        ),
        None,
    )
    if hit is None:
        print(
            f"time to goal: not reached within {args.goal_budget} env steps "
            f"({res.wall_time_s:.0f} s)"
        )
    else:
        m = by_step[hit]
        print(
            f"time to goal >= {args.goal_rate:.1%} with collisions <= "
            f"{args.max_collision_rate:.2%} (Oracle DQN, 200 eval episodes): "
            f"{m['wall_time_s']:.0f} s wall, {hit} env steps "
            f"(goal {m['goal_rate']:.1%}, collision {m['collision_rate']:.1%}); "
            f"the paper's Oracle DQN trained for 31 h"
        )


if __name__ == "__main__":
    main()
