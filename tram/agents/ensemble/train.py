"""Train an Ensemble RPF on a native batched environment (Paper C, Algorithm 2, §3.5).

Each batch step of `num_envs` environments in lockstep is

    act       Thompson sampling: environment e follows member nu_e greedily, nu_e ~ U{1..K}
              drawn when its episode starts (Alg. 2 lines 7-9); absent cars Q-masked
    simulate  env.step (same-step autoreset)                                   (line 10)
    store     each transition once, admitted to member k's replay m_k with probability p_add,
              drawn per member (lines 11-13); a timed-out episode's last transition is not
              stored (§3.5, `drop_truncated`)
    learn     every member a mini-batch from its own m_k, one backward and one Adam step for all
              K (lines 14-15), `grad_steps_per_env_step` per collected transition
    evaluate  every `eval_every` env steps on the fixed test episodes: the mean-Q policy
              without the criterion (c_v_safe = inf), with the chosen action's c_v (Figs. 4-5)

Shared with the DQN loop (`tram.agents.dqn.train`), not copied: the learner (`DQNLearner`, one
update over the member axis, double-DQN target with Q_k^- = f_k^- + beta p_k, Huber loss,
target copies), the ensemble and its replay (`tram.agents.grouped`: build_ensemble,
BootstrapReplay, draw_acting_members, thompson_actions), the evaluation rollout
(`tram.contract.rollout.evaluate`) and the learning-curve metrics (`outcome_metrics`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.learner import DQNLearner
from tram.agents.dqn.network import InputScaler
from tram.agents.dqn.train import TrainResult, outcome_metrics
from tram.agents.ensemble.agent import RPFAgent, percentiles
from tram.agents.ensemble.config import LoopConfig
from tram.agents.grouped.bootstrap import BootstrapReplay
from tram.agents.grouped.rpf import (
    RPFConfig,
    build_ensemble,
    draw_acting_members,
    ensemble_q,
    thompson_actions,
)
from tram.contract.envs import EnvKind
from tram.contract.rollout import evaluate


def train_rpf(
    config: DQNConfig,
    rpf: RPFConfig,
    env_kind: EnvKind,
    env_params: dict[str, Any] | None,
    *,
    seed: int,
    total_env_steps: int,
    checkpoint_path: str | Path,
    loop: LoopConfig | None = None,
    observation: str = "observed",
    on_progress: Callable[[int, int], None] | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> TrainResult:
    """Train one K-member ensemble on `env_kind`; deterministic given `seed` (member weights,
    environments, acting members, bootstrap admissions and mini-batches all flow from it).
    `on_step(state)` (tests, diagnostics) sees every batch step: nu, actions, info, the replay."""
    cfg, K = config, rpf.members
    loop = loop or LoopConfig()
    start_wall = time.perf_counter()
    torch.set_num_threads(cfg.torch_threads)
    rng = np.random.default_rng(seed)

    env = env_kind.make_vec(env_params, cfg.num_envs, seed, observation)
    layout, E = env.layout, cfg.num_envs
    n_actions = int(env.single_action_space.n)
    if cfg.normalize and env_kind.scaler is not None:
        scaler = env_kind.scaler(env_params, layout)
    else:
        scaler = InputScaler.identity(layout.ego_dim, layout.car_features, layout.n_cars)
    network = build_ensemble(
        cfg, rpf, seed, layout.ego_dim, layout.car_features, layout.n_cars, n_actions
    )
    learner = DQNLearner(cfg, network)
    replay = BootstrapReplay(
        cfg.replay_size, layout.dim, K, rpf.p_add, n_actions if cfg.q_masking else None
    )
    fallback = getattr(env, "fallback_action", None)
    # the mean-Q policy without the criterion, on the learner's own (online) group
    agent = RPFAgent(
        learner.online,
        cfg,
        rpf,
        observation,
        c_v_safe=float("inf"),
        scaler=scaler,
        fallback_action=fallback,
        record_steps=True,
    )
    eval_factory = lambda n: env_kind.make_vec(env_params, n, cfg.eval_seed, observation)

    metrics: list[tuple[int, str, float]] = []
    timing = {"simulate": 0.0, "act": 0.0, "learn": 0.0, "store": 0.0, "evaluate": 0.0}
    env_steps = batch_steps = episodes = stored = 0
    grad_credit, losses, next_eval = 0.0, [], cfg.eval_every

    def run_evaluation(step: int) -> None:
        t = time.perf_counter()
        agent.clear_steps()
        res = evaluate(agent, eval_factory, cfg.eval_episodes, batch_size=cfg.eval_batch)
        for name, value in outcome_metrics(res, env_kind.outcomes).items():
            metrics.append((step, name, value))
        for name, value in percentiles(agent.chosen_cv(cfg.eval_episodes)).items():
            metrics.append((step, name, value))  # Fig. 5: c_v of the chosen action
        agent.clear_steps()
        if losses:
            metrics.append((step, "loss", float(np.mean(losses))))  # mean over members too
            losses.clear()
        metrics.append((step, "train_episodes", float(episodes)))
        metrics.append((step, "stored_transitions", float(stored)))
        metrics.append((step, "wall_time_s", time.perf_counter() - start_wall))
        timing["evaluate"] += time.perf_counter() - t

    def q_mask(info: dict, key: str = "action_mask") -> np.ndarray | None:
        if not cfg.q_masking:
            return None
        m = info.get(key, info.get("action_mask"))
        return None if m is None else np.asarray(m, bool)

    obs, info = env.reset()
    obs_n, mask = scaler(obs), q_mask(info)
    nu = draw_acting_members(rng, K, None, np.ones(E, bool))
    while env_steps < total_env_steps:
        # --- act: member nu_e, greedily (Alg. 2 line 9) ---
        t0 = time.perf_counter()
        with torch.no_grad():
            q = ensemble_q(learner.online, torch.from_numpy(obs_n), K).numpy()
        actions = thompson_actions(q, nu, mask)
        # --- simulate (line 10) ---
        t1 = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(actions)
        # --- store (lines 11-13): o' is the final observation where an episode ended ---
        t2 = time.perf_counter()
        terminated, truncated = np.asarray(terminated), np.asarray(truncated)
        keep = ~truncated if loop.drop_truncated else np.ones(E, bool)
        next_n = scaler(info["final_obs"])
        next_mask = q_mask(info, "final_action_mask")
        if keep.any():
            replay.add_batch(
                obs_n[keep],
                actions[keep],
                np.asarray(reward, np.float32)[keep],
                next_n[keep],
                terminated[keep].astype(np.float32),
                rng,
                next_mask=None if next_mask is None else next_mask[keep],
            )
            stored += int(keep.sum())
        done = terminated | truncated
        episodes += int(done.sum())
        if on_step is not None:
            on_step(
                {
                    "nu": nu.copy(),
                    "actions": actions,
                    "q": q,
                    "mask": mask,
                    "info": info,
                    "done": done,
                    "keep": keep,
                    "replay": replay,
                }
            )
        nu = draw_acting_members(rng, K, nu, done)  # a new member for every new episode (l. 7)
        obs_n = next_n if not done.any() else scaler(obs)
        mask = q_mask(info)
        env_steps += E
        batch_steps += 1
        # --- learn (lines 14-15): a fixed ratio of gradient steps per collected transition ---
        t3 = time.perf_counter()
        if (
            env_steps >= cfg.learning_starts
            and batch_steps % cfg.train_every == 0
            and (replay.count > 0).all()
        ):
            grad_credit += cfg.grad_steps_per_env_step * E * cfg.train_every
            n_updates = int(grad_credit)
            grad_credit -= n_updates
            for _ in range(n_updates):
                losses.append(learner.update(replay.sample(cfg.batch_size, rng)))
        t4 = time.perf_counter()
        timing["act"] += t1 - t0
        timing["simulate"] += t2 - t1
        timing["store"] += t3 - t2
        timing["learn"] += t4 - t3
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
