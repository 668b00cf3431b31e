"""Benchmark Paper B's training: DRQN + MPC against DRQN + SM on the same budget (target:
DRQN + MPC within 3x the wall time of DRQN + SM).

    OMP_NUM_THREADS=1 python bench/bench_paper_b_train.py [--env-steps 4000] [--crossings 1]
                                                          [--repeats 1] [--smoke]

Trains the stg_drqn agent with Q-masking (Paper B §5.1-§5.2, the profiles' 0.25 gradient
steps per env step, 16 environments in lockstep) on env kind stg_b, once with ego_controller
"sliding_mode" and once "mpc", with one learning-curve evaluation of 300 episodes (as the
profiles' eval_every), timed in interleaved rounds (load hits both alike); prints wall and
CPU seconds of each, their ratio MPC / SM against the target, and the env-step costs alone
(random Q-masked actions on a 16-env batch, no learning): the MPC planner's share.
--smoke: a few hundred env steps (tests/test_bench.py).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from tram.agents.paper_a.config import DRQNConfig  # noqa: E402
from tram.agents.paper_a.train import train_paper_a  # noqa: E402
from tram.contract.envs import env_kinds  # noqa: E402
from tram.sim.stg.paper_b import PaperBVecEnv  # noqa: E402

CONTROLLERS = ("sliding_mode", "mpc")


def train_once(controller: str, crossings: int, env_steps: int, eval_episodes: int) -> tuple:
    """(wall s, CPU s) of one training of env_steps on the controller's scenario."""
    cfg = DRQNConfig.from_dict(
        {
            "q_masking": True,
            "grad_steps_per_env_step": 0.25,
            "learning_starts": min(1_000, env_steps // 2),
            "eps_decay_steps": env_steps // 2,
            "eval_every": env_steps,
            "eval_episodes": eval_episodes,
            "eval_batch": eval_episodes,
        }
    )
    params = {"ego_controller": controller, "crossings": crossings}
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu = time.perf_counter(), time.process_time()
        train_paper_a(
            cfg,
            env_kinds()["stg_b"],
            params,
            seeds=[0],
            observation="observed",
            total_env_steps=env_steps,
            checkpoint_paths=[Path(tmp) / "ckpt.pt"],
        )
        return time.perf_counter() - wall, time.process_time() - cpu


def env_step_ms(controller: str, crossings: int, steps: int) -> float:
    """CPU ms per env step (a transition) of a 16-env batch under random Q-masked actions."""
    env = PaperBVecEnv({"ego_controller": controller, "crossings": crossings}, num_envs=16)
    _, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    t = time.process_time()
    for _ in range(steps):
        mask = info["action_mask"]
        a = np.array([rng.choice(np.flatnonzero(m)) for m in mask])
        _, _, _, _, info = env.step(a)
    return 1e3 * (time.process_time() - t) / (steps * 16)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--env-steps", type=int, default=4_000)
    ap.add_argument("--eval-episodes", type=int, default=300)
    ap.add_argument("--crossings", type=int, default=1, choices=(1, 2))
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--smoke", action="store_true", help="a few hundred env steps (tests)")
    args = ap.parse_args()
    if args.smoke:
        args.env_steps, args.eval_episodes, args.repeats = 320, 16, 1
    torch.set_num_threads(1)
    env_step_ms("mpc", args.crossings, 2)  # compile the numba kernel outside the timings
    times: dict[str, list[tuple[float, float]]] = {c: [] for c in CONTROLLERS}
    for _ in range(args.repeats):
        for c in CONTROLLERS:
            times[c].append(train_once(c, args.crossings, args.env_steps, args.eval_episodes))
    print(
        f"DRQN + Q-masking, {args.env_steps:,} env steps (16 envs, 0.25 gradient steps per env "
        f"step), one evaluation of {args.eval_episodes} episodes, crossings = {args.crossings}; "
        f"median of {args.repeats}"
    )
    wall = {c: statistics.median(t[0] for t in times[c]) for c in CONTROLLERS}
    cpu = {c: statistics.median(t[1] for t in times[c]) for c in CONTROLLERS}
    for c in CONTROLLERS:
        print(f"  {c:>12}: {wall[c]:7.1f} s wall, {cpu[c]:7.1f} s CPU")
    ratio = wall["mpc"] / wall["sliding_mode"]
    verdict = "within" if ratio <= 3.0 else "NOT within"
    print(
        f"  MPC / SM: {ratio:.2f}x wall, {cpu['mpc'] / cpu['sliding_mode']:.2f}x CPU ({verdict} the 3x target)"
    )
    steps = 20 if args.smoke else 200
    ms = {c: env_step_ms(c, args.crossings, steps) for c in CONTROLLERS}
    print(
        f"  env step alone (16 envs, random masked actions): SM {ms['sliding_mode']:.3f} ms, "
        f"MPC {ms['mpc']:.3f} ms a transition ({ms['mpc'] / ms['sliding_mode']:.2f}x)"
    )


if __name__ == "__main__":
    main()
