"""Benchmark a QPF gradient step (Paper D Fig. 3) on one core.

    OMP_NUM_THREADS=1 python bench/bench_qpf.py [--repeats 7] [--steps 10] [--batch 128]

One DQNLearner.update (double-DQN target, MSE, Adam) at batch 128 over M = 100 particles of
N = 4 cars, for three networks with the same weights and the same function, timed in
interleaved blocks so that load from other processes hits every contender alike:

    batched   tram.agents.paper_d.qpf_network.ParticleSetNet: one batched op over (batch x particles),
              the ego share and the Q head once per belief, s' forward apart from the gradient
    before    the previous forward (particle-expanded ego encoding concatenated to every
              particle, head per particle, one online pass over [s; s'])
    loop      the Fig. 2 network once per particle, then the weighted mean (`per_particle_q`)

Prints the median ms per step as wall time and as this process's CPU time (the machine is
shared: CPU time is what one core spends), and the ratios; then the step's matmul FLOPs
(~1.1 G at batch 128 x 100 particles: three forwards and one backward of the 128 -> 64 joint
layer on 12,800 rows carry 95 % of them) against the fp32 rate this core reaches on those
shapes, i.e. the arithmetic floor of a step (~9-11 ms on this machine class: the 10 ms target
sits on it; bf16 autocast was measured at 14.4 vs 17.3 ms, with Q off by ~1 %: not used).
`--profile` adds a torch profiler table of the batched step (ops by self CPU time, with their
shapes).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBuffer
from tram.agents.paper_d.qpf_network import ParticleSetNet, build_particle_network, per_particle_q

EGO, CARS, FEATURES = 5, 4, 4


class PreviousParticleSetNet(ParticleSetNet):
    """The forward before issue 10: ego encoding expanded to and concatenated with every
    particle, Q head per particle, then the weighted sum; one online pass over [s; s']."""

    concat_double_forward = True

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        ego, cars, w = self.split_particles(obs)
        present = (cars != self.absent_value).any(-1) if self.empty_cars == "mask" else None
        h_ego = self.ego(ego).unsqueeze(-2).expand(*obs.shape[:-1], self.n_particles, -1)
        h = torch.cat([h_ego, self.pool(self.car(cars), present)], dim=-1)
        return (w.unsqueeze(-1) * self.head(self.joint(h))).sum(-2)


class LoopParticleSetNet(ParticleSetNet):
    """The Fig. 2 network run once per particle (the definition of QPF's Q)."""

    concat_double_forward = True  # a loop is bound by per-op overhead: one pass over [s; s']

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return per_particle_q(self, obs)


def make_learner(cls, cfg: DQNConfig, M: int, state: dict) -> DQNLearner:
    net = cls(
        EGO,
        FEATURES,
        CARS,
        2,
        M,
        ego_hidden=cfg.ego_hidden,
        car_hidden=cfg.car_hidden,
        joint_hidden=cfg.joint_hidden,
    )
    net.load_state_dict(state)
    return DQNLearner(cfg, net)


def replay(dim: int, M: int, n: int, rng: np.random.Generator) -> ReplayBuffer:
    """Particle-set transitions: ego, M x N x 4 cars (some slots absent = -1), normalised weights."""
    obs = rng.normal(size=(n, dim)).astype(np.float32)
    cars = obs[:, EGO : EGO + M * CARS * FEATURES].reshape(n, M, CARS, FEATURES)
    cars[:, :, 3, :] = -1.0  # the fourth slot empty, as often on the road
    w = rng.random((n, M)).astype(np.float32)
    obs[:, -M:] = w / w.sum(1, keepdims=True)
    buf = ReplayBuffer(n, dim)
    buf.add_batch(
        obs, rng.integers(0, 2, n), rng.normal(size=n), np.roll(obs, 1, axis=0), rng.random(n) < 0.1
    )
    return buf


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=10, help="gradient steps per timed block")
    ap.add_argument(
        "--loop-steps", type=int, default=2, help="gradient steps per block of the loop"
    )
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    M, B = args.particles, args.batch
    cfg = DQNConfig(batch_size=B)
    torch.manual_seed(0)
    state = build_particle_network(cfg, EGO, FEATURES, CARS, 2, M).state_dict()
    rng = np.random.default_rng(0)
    buf = replay(EGO + M * (CARS * FEATURES + 1), M, 2048, rng)
    learners = {
        name: make_learner(cls, cfg, M, state)
        for name, cls in (
            ("batched", ParticleSetNet),
            ("before", PreviousParticleSetNet),
            ("loop", LoopParticleSetNet),
        )
    }

    x = torch.from_numpy(buf.sample(8, rng).obs)
    with torch.no_grad():
        q = {k: lr.online(x) for k, lr in learners.items()}
    err = max(float((q[k] - q["loop"]).abs().max()) for k in q)
    print(
        f"torch {torch.__version__}, 1 thread, batch {B}, M = {M} particles x {CARS} cars; "
        f"max |Q - Q_loop| = {err:.1e}"
    )

    steps = {"batched": args.steps, "before": args.steps, "loop": args.loop_steps}
    wall: dict[str, list[float]] = {k: [] for k in learners}
    cpu: dict[str, list[float]] = {k: [] for k in learners}
    batches = [buf.sample(B, rng) for _ in range(max(steps.values()))]
    for lr in learners.values():  # warm-up
        lr.update(batches[0])
    for _ in range(args.repeats):
        for name, lr in learners.items():
            n = steps[name]
            t, c = time.perf_counter(), time.process_time()
            for b in batches[:n]:
                lr.update(b)
            wall[name].append((time.perf_counter() - t) / n * 1e3)
            cpu[name].append((time.process_time() - c) / n * 1e3)
    med = {k: (statistics.median(wall[k]), statistics.median(cpu[k])) for k in learners}
    print(f"QPF gradient step, median of {args.repeats} interleaved blocks (ms per step)")
    print(f"{'':10s} {'wall':>8s} {'cpu':>8s} {'loop/this (cpu)':>16s}")
    for name, (w, c) in med.items():
        print(f"{name:10s} {w:8.1f} {c:8.1f} {med['loop'][1] / c:15.1f}x")
    print(
        f"batched vs before: {med['before'][1] / med['batched'][1]:.2f}x (cpu); "
        f"target <= 10 ms: {'met' if med['batched'][1] <= 10 else 'not met'} ({med['batched'][1]:.1f} ms cpu)"
    )

    # the arithmetic floor: the step's matmul FLOPs at the rate this core reaches on them
    J, P = cfg.joint_hidden[0], CARS * cfg.car_hidden[0]
    rows, car_rows = B * M, B * M * CARS
    joint = 2 * rows * P * J  # first joint layer, the (B x M) x P x J product
    car = 2 * car_rows * (FEATURES + 1) * cfg.car_hidden[0]
    flops = 3 * (joint + car) + 2 * joint + car  # 3 forwards (s, s' online, s' target), backward
    a, w, g = torch.randn(rows, P), torch.randn(P, J), torch.randn(rows, J)
    rate = []
    for _ in range(args.repeats):
        c = time.process_time()
        for _ in range(5):
            a @ w
            a.t() @ g
            g @ w.t()
        rate.append(15 * joint / (time.process_time() - c))
    gflops = statistics.median(rate) / 1e9
    print(
        f"matmul FLOPs per step {flops / 1e9:.2f} G; this core's fp32 mm rate on the joint "
        f"layer's shapes {gflops:.0f} GFLOP/s: floor {flops / gflops / 1e6:.1f} ms "
        f"(batched reaches {flops / med['batched'][1] / 1e6:.0f} GFLOP/s overall)"
    )

    if args.profile:
        from torch.profiler import ProfilerActivity, profile

        lr = learners["batched"]
        with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
            for b in batches[: args.steps]:
                lr.update(b)
        print(
            prof.key_averages(group_by_input_shape=True).table(
                sort_by="self_cpu_time_total",
                row_limit=25,
                max_name_column_width=32,
                max_shapes_column_width=70,
            )
        )


if __name__ == "__main__":
    main()
