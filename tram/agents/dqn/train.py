"""Train a DQN on the native batched intersection environment (Paper D, Algorithm 5).

The loop reads top to bottom; each batch step of `num_envs` environments in lockstep is

    act       epsilon-greedy on Q(o, .; theta)                         (Alg. 5 lines 7-11)
    simulate  env.step (same-step autoreset)                           (line 12)
    store     (o, a, r, o', terminated) for every env in the replay    (line 14)
    learn     grad_steps_per_env_step * num_envs * train_every updates (lines 15-18)
    evaluate  every `eval_every` env steps: greedy, fixed episodes

o' is info["final_obs"] (the last observation of a finished episode, not the next episode's
first one). Only terminal outcomes cut the bootstrap; a timeout is a truncation and bootstraps.
The environment comes from its env kind (tram.runner.envs.EnvKind): its factory, its scaler and
its outcome spec (learning-curve rates per outcome label). Paper D's Oracle DQN is
observation="oracle" (D.11), the DQN without intention observation="observed" (D.12).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tram.agents.dqn.agent import DQNAgent
from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.learner import DQNLearner
from tram.agents.dqn.network import InputScaler, build_network
from tram.agents.dqn.replay import ReplayBuffer
from tram.agents.dqn.schedules import LinearSchedule
from tram.runner.envs import EnvKind, OutcomeSpec
from tram.runner.rollout import EpisodeResults, evaluate

EnvFactory = Callable[[int, int, str], Any]  # (num_envs, seed, observation) -> vector env


@dataclass
class TrainResult:
    """What a training run produced; `metrics` are (env_step, name, value) rows."""

    checkpoint_path: Path
    agent: DQNAgent
    metrics: list[tuple[int, str, float]] = field(default_factory=list)
    wall_time_s: float = 0.0
    env_steps: int = 0
    grad_steps: int = 0
    episodes: int = 0
    timing: dict[str, float] = field(default_factory=dict)  # seconds per stage


def outcome_metrics(res: EpisodeResults, outcomes: OutcomeSpec) -> dict[str, float]:
    """Learning-curve metrics of one evaluation: outcome rates, mean return, mean success time."""
    out = {f"{name}_rate": float(np.mean(res.outcome == code)) for code, name in outcomes.codes.items()}
    out["mean_return"] = float(np.mean(res.episode_return))
    success = np.isin(res.outcome, outcomes.success_codes)
    out["success_time"] = float(np.mean(res.time[success])) if success.any() else float("nan")
    return out


def train(
    config: DQNConfig,
    env_kind: EnvKind,
    env_params: dict[str, Any] | None,
    *,
    seed: int,
    observation: str,
    total_env_steps: int,
    checkpoint_path: str | Path,
    on_progress: Callable[[int, int], None] | None = None,
    env_factory: EnvFactory | None = None,
) -> TrainResult:
    """Train one DQN on `env_kind` with resolved `env_params`; deterministic given `seed`
    (torch, numpy and environment seeds). `env_factory` replaces the kind's factory (belief
    environments, toy environments in tests)."""
    cfg = config
    start_wall = time.perf_counter()
    # --- seeding: all randomness flows from `seed` ---
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    make_env = env_factory or (lambda n, env_seed, obs: env_kind.make_vec(env_params, n, env_seed, obs))

    # --- environment, network, replay ---
    env = make_env(cfg.num_envs, seed, observation)
    layout = env.layout
    n_actions = int(env.single_action_space.n)
    if cfg.normalize and env_kind.scaler is not None:
        scaler = env_kind.scaler(env_params, layout)
    else:
        scaler = InputScaler.identity(layout.ego_dim, layout.car_features, layout.n_cars)
    network = build_network(cfg, layout.ego_dim, layout.car_features, layout.n_cars, n_actions)
    # An environment may bring its own network and scaler for a non-flat observation (QPF's
    # particle set, tram.belief.env.BeliefVecEnv): optional hooks, None keeps the defaults.
    if getattr(env, "make_network", None) is not None:
        network = env.make_network(cfg, n_actions) or network
        scaler = env.make_scaler(env_params, cfg.normalize) or scaler
    learner = DQNLearner(cfg, network)
    replay = ReplayBuffer(cfg.replay_size, layout.dim, n_actions if cfg.q_masking else None)
    epsilon = LinearSchedule(cfg.eps_start, cfg.eps_end, cfg.eps_decay_steps)
    agent = DQNAgent(learner.online, cfg, observation, scaler=scaler)
    eval_factory = lambda n: make_env(n, cfg.eval_seed, observation)  # noqa: E731  fixed episodes

    metrics: list[tuple[int, str, float]] = []
    timing = {"simulate": 0.0, "act": 0.0, "learn": 0.0, "store": 0.0, "evaluate": 0.0}
    env_steps = batch_steps = episodes = 0
    grad_credit, losses, next_eval = 0.0, [], cfg.eval_every

    def run_evaluation(step: int) -> None:
        t = time.perf_counter()
        res = evaluate(agent, eval_factory, cfg.eval_episodes, batch_size=cfg.eval_batch)
        for name, value in outcome_metrics(res, env_kind.outcomes).items():
            metrics.append((step, name, value))
        metrics.append((step, "epsilon", epsilon(step)))
        if losses:
            metrics.append((step, "loss", float(np.mean(losses))))
            losses.clear()
        metrics.append((step, "train_episodes", float(episodes)))
        # Wall time so far (evaluations included): learning curves against time, time to a goal.
        metrics.append((step, "wall_time_s", time.perf_counter() - start_wall))
        timing["evaluate"] += time.perf_counter() - t

    obs, info = env.reset()
    obs_n = scaler(obs)
    mask = info.get("action_mask") if cfg.q_masking else None
    while env_steps < total_env_steps:
        # --- act: epsilon-greedy (Alg. 5 lines 7-11) ---
        t0 = time.perf_counter()
        actions = learner.act(obs_n, epsilon(env_steps), rng, mask)
        # --- simulate (line 12) ---
        t1 = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(actions)
        # --- store (line 14): o' is the final observation where an episode ended ---
        t2 = time.perf_counter()
        next_n = scaler(info["final_obs"])
        next_mask = info.get("final_action_mask", info.get("action_mask")) if cfg.q_masking else None
        replay.add_batch(obs_n, actions, reward, next_n, terminated, next_mask)
        done = np.asarray(terminated) | np.asarray(truncated)
        episodes += int(done.sum())
        obs_n = next_n if not done.any() else scaler(obs)
        mask = info.get("action_mask") if cfg.q_masking else None
        env_steps += cfg.num_envs
        batch_steps += 1
        # --- learn (lines 15-18): a fixed ratio of gradient steps per collected transition ---
        t3 = time.perf_counter()
        if env_steps >= cfg.learning_starts and batch_steps % cfg.train_every == 0:
            grad_credit += cfg.grad_steps_per_env_step * cfg.num_envs * cfg.train_every
            n_updates = int(grad_credit)
            grad_credit -= n_updates
            for _ in range(n_updates):
                losses.append(learner.update(replay.sample(cfg.batch_size, rng)))
        t4 = time.perf_counter()
        timing["act"] += t1 - t0
        timing["simulate"] += t2 - t1
        timing["store"] += t3 - t2
        timing["learn"] += t4 - t3
        # --- evaluate: greedy policy on the fixed evaluation episodes ---
        if env_steps >= next_eval:
            run_evaluation(env_steps)
            next_eval += cfg.eval_every
        if on_progress is not None:
            on_progress(min(env_steps, total_env_steps), total_env_steps)
    if not metrics or metrics[-1][0] != env_steps:
        run_evaluation(env_steps)
    env.close()

    checkpoint_path = Path(checkpoint_path)
    checkpoint_path.parent.mkdir(parents=True, exist_ok=True)
    agent.save(checkpoint_path)
    return TrainResult(
        checkpoint_path=checkpoint_path,
        agent=agent,
        metrics=metrics,
        wall_time_s=time.perf_counter() - start_wall,
        env_steps=env_steps,
        grad_steps=learner.grad_steps,
        episodes=episodes,
        timing=timing,
    )
