"""Train a DQN on the native batched intersection environment (Paper D, Algorithm 5).

The loop reads top to bottom; each batch step of `num_envs` environments in lockstep is

    act       epsilon-greedy on Q(o, .; theta)                         (Alg. 5 lines 7-11)
    simulate  env.step (same-step autoreset)                           (line 12)
    store     (o, a, r, o', terminated) for every env in the replay    (line 14)
    learn     grad_steps_per_env_step * num_envs * train_every updates (lines 15-18)
    evaluate  every `eval_every` env steps: greedy, fixed episodes

o' is info["final_obs"] (the last observation of a finished episode, not the next episode's
first one). Only terminal outcomes cut the bootstrap; a timeout is a truncation and bootstraps.
Oracle DQN: observation="oracle" (D.11); DQN without intention: observation="observed" (D.12).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from tram.agents.dqn.agent import DQNAgent
from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.learner import DQNLearner
from tram.agents.dqn.network import InputScaler, build_network
from tram.agents.dqn.replay import ReplayBuffer
from tram.agents.dqn.schedules import LinearSchedule
from tram.runner.rollout import EpisodeResults, evaluate

# Outcome codes of tram.sim.outcomes.Outcome (kept here so toy environments in tests need no sim).
OUTCOME_NAMES = {1: "goal", 2: "collision", 3: "safe_stop", 4: "deadlock", 5: "timeout"}
SUCCESS_CODES = (1, 3)  # goal, safe stop: "success states" of Paper D, Sect. 5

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


def default_env_factory(env_params) -> EnvFactory:
    from tram.sim.vector_env import IntersectionVecEnv

    return lambda num_envs, seed, observation: IntersectionVecEnv(env_params, num_envs, seed, observation=observation)


def scaler_for(env_params, layout) -> InputScaler:
    """Scales that bring every feature to about [-1, 1] (Papers B, C), from the scenario's ranges."""
    g = lambda name, default: float(getattr(env_params, name, default))  # noqa: E731
    ego_start_max = g("ego_start_max", 80.0)
    ranges = {
        "p_goal": ego_start_max + g("lane_width", 3.5) + g("goal_distance", 10.0),
        "p_int": ego_start_max,
        "v_ego": max(g("ego_v_desired", 5.0), g("ego_v0", 5.0)),
        "t_stop": g("T_stop", 10.0),
        "p_hat": g("p_lim", 50.0),
        "p": g("p_lim", 50.0),
        "v_hat": max(g("v_desired_max", 7.0), g("v0_max", 7.0)),
        "v": max(g("v_desired_max", 7.0), g("v0_max", 7.0)),
    }
    ego = tuple(ranges.get(n, 1.0) for n in layout.ego_names)
    cars = tuple(ranges.get(n, 1.0) for n in layout.car_names)  # intentions are one-hot already
    return InputScaler(ego, cars, layout.n_cars)


def outcome_metrics(res: EpisodeResults) -> dict[str, float]:
    """Learning-curve metrics of one evaluation: outcome rates, mean return, mean success time."""
    out = {f"{name}_rate": float(np.mean(res.outcome == code)) for code, name in OUTCOME_NAMES.items()}
    out["mean_return"] = float(np.mean(res.episode_return))
    success = np.isin(res.outcome, SUCCESS_CODES)
    out["success_time"] = float(np.mean(res.time[success])) if success.any() else float("nan")
    return out


def train(
    config: DQNConfig,
    env_params,
    *,
    seed: int,
    observation: str,
    total_env_steps: int,
    checkpoint_path: str | Path,
    on_progress: Callable[[int, int], None] | None = None,
    env_factory: EnvFactory | None = None,
) -> TrainResult:
    """Train one DQN; deterministic given `seed` (torch, numpy and environment seeds)."""
    cfg = config
    start_wall = time.perf_counter()
    # --- seeding: all randomness flows from `seed` ---
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    make_env = env_factory or default_env_factory(env_params)

    # --- environment, network, replay ---
    env = make_env(cfg.num_envs, seed, observation)
    layout = env.layout
    n_actions = int(env.single_action_space.n)
    scaler = scaler_for(env_params, layout) if cfg.normalize else InputScaler.identity(
        layout.ego_dim, layout.car_features, layout.n_cars)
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
        for name, value in outcome_metrics(res).items():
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
