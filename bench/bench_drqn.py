"""Benchmark Paper A's DRQN update against its DQN on one core.

    OMP_NUM_THREADS=1 python bench/bench_drqn.py [--repeats 5] [--grad-steps 500]

Gradient steps per CPU second of this process (the machine is shared) on synthetic replay of
the STG observation (10 ego features, 4 cars of 5, 6 actions; Paper A §6.3):
1. the DQN on a single observation (stg_dqn: eqs. A.9-A.12, A.14) at batch 32;
2. the DRQN (stg_drqn: the LSTM of A.13) at batch 32 windows of sequence 4 (the loss on the
   last step, the first 3 warm up; each window also runs o' of its last transition);
3. for reference, the DRQN with an LSTM of 32 instead of 64, and the Fig. 2 DQN of Papers C
   and D (its gradient by hand) at batch 32.
Medians over repeats, timed in interleaved rounds (load hits every variant alike), each rate
beside its ratio to the Paper A DQN of the same dropout setting; then the DRQN / DQN ratio
against the target (at least half the DQN's rate).

Per sample the DQN's update runs 3 observations through a network (s and s' online, s'
target), the DRQN's 10 (a window of 4 and its o', online and target) and 10 LSTM steps, with
backpropagation through the 4 steps of the window: an update that is bound by arithmetic
(small matrices, tanh) rather than by per-call overhead costs about 3x the DQN's.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBuffer, build_network
from tram.agents.paper_a.config import DRQNConfig, PaperAConfig
from tram.agents.paper_a.learner import DRQNLearner
from tram.agents.paper_a.network import build_paper_a_network
from tram.agents.paper_a.replay import SequenceReplay
from tram.sim.layout import ObservationLayout

EGO, N_CARS, CAR_F, N_ACTIONS, NUM_ENVS = 10, 4, 5, 6, 16
LAYOUT = ObservationLayout(
    EGO, N_CARS, CAR_F, tuple(f"e{i}" for i in range(EGO)), tuple(f"c{i}" for i in range(CAR_F))
)
DIM = LAYOUT.dim


def make(kind: str, cfg, rng: np.random.Generator):
    """(learner, replay) filled with `cfg.replay_size` random transitions (episodes of ~20)."""
    torch.manual_seed(0)
    n = cfg.replay_size
    if kind == "drqn":
        learner = DRQNLearner(cfg, build_paper_a_network(cfg, LAYOUT, N_ACTIONS))
        buf = SequenceReplay(n, DIM, NUM_ENVS, cfg.seq_len)
        for _ in range(buf.rows):
            o = rng.uniform(-1, 1, (NUM_ENVS, DIM)).astype(np.float32)
            done = rng.random(NUM_ENVS) < 0.05
            buf.add_batch(
                o,
                rng.integers(0, N_ACTIONS, NUM_ENVS),
                rng.normal(size=NUM_ENVS),
                o,
                done.astype(np.float32),
            )
            buf.episodes_done(done)
        return learner, buf
    if kind == "dqn":
        net = build_paper_a_network(cfg, LAYOUT, N_ACTIONS)
    else:  # the Fig. 2 network of Papers C, D
        net = build_network(cfg, EGO, CAR_F, N_CARS, N_ACTIONS)
    buf = ReplayBuffer(n, DIM)
    buf.add_batch(
        rng.uniform(-1, 1, (n, DIM)).astype(np.float32),
        rng.integers(0, N_ACTIONS, n),
        rng.normal(size=n),
        rng.uniform(-1, 1, (n, DIM)).astype(np.float32),
        rng.random(n) < 0.05,
    )
    return DQNLearner(cfg, net), buf


def rate(learner, buf, cfg, rng, n_steps: int) -> float:
    """Gradient steps per CPU second (sampling included, as in training)."""
    t = time.process_time()
    for _ in range(n_steps):
        learner.update(buf.sample(cfg.batch_size, rng))
    return n_steps / (time.process_time() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--grad-steps", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=100, help="gradient steps before timing")
    ap.add_argument("--replay", type=int, default=20_000, help="transitions in each replay")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, batch 32, "
        f"DRQN sequence 4; observation {DIM} (ego {EGO}, {N_CARS} cars of {CAR_F}), "
        f"{N_ACTIONS} actions"
    )
    common = dict(batch_size=32, replay_size=args.replay)
    # name -> (learner kind, config, the stg_dqn row it is compared with)
    variants = {}
    for dropout in (0.2, 0.0):
        dqn = f"stg_dqn  (dropout {dropout:g})"
        variants[dqn] = ("dqn", PaperAConfig(dropout=dropout, **common), dqn)
        variants[f"stg_drqn (dropout {dropout:g})"] = (
            "drqn",
            DRQNConfig(dropout=dropout, **common),
            dqn,
        )
    base0 = "stg_dqn  (dropout 0)"
    variants["stg_drqn (dropout 0, lstm 32)"] = (
        "drqn",
        DRQNConfig(dropout=0.0, lstm_hidden=32, **common),
        base0,
    )
    variants["Fig. 2 DQN (Papers C, D)"] = ("fig2", DQNConfig(**common), base0)
    rng = np.random.default_rng(0)
    built = {name: (*make(kind, cfg, rng), cfg) for name, (kind, cfg, _) in variants.items()}
    for learner, buf, cfg in built.values():
        rate(learner, buf, cfg, rng, args.warmup)
    rates: dict[str, list[float]] = {name: [] for name in built}
    for _ in range(args.repeats):  # interleaved: every variant once per round
        for name, (learner, buf, cfg) in built.items():
            rates[name].append(rate(learner, buf, cfg, rng, args.grad_steps))
    med = {name: statistics.median(r) for name, r in rates.items()}
    for name, (_, _, base) in variants.items():
        r = med[name]
        print(f"grad steps/s  {name:30s}: {r:8.0f}  {r / med[base]:5.2f}x {base}")
    for dropout in ("0.2", "0"):
        ratio = med[f"stg_drqn (dropout {dropout})"] / med[f"stg_dqn  (dropout {dropout})"]
        print(
            f"DRQN (32 x 4) / DQN (32), dropout {dropout}: {ratio:.2f}x; target >= 0.50x: "
            f"{'met' if ratio >= 0.5 else 'not met'}"
        )


if __name__ == "__main__":
    main()
