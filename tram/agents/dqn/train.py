"""Train a DQN on the native batched intersection environment (Paper D, Algorithm 5).

The loop reads top to bottom; each batch step of `num_envs` environments in lockstep is

    act       epsilon-greedy on Q(o, .; theta)                         (Alg. 5 lines 7-11)
    simulate  env.step (same-step autoreset)                           (line 12)
    store     (o, a, r, o', terminated) for every env in the replay    (line 14)
    learn     grad_steps_per_env_step * num_envs * train_every updates (lines 15-18)
    evaluate  every `eval_every` env steps: greedy, fixed episodes

o' is info["final_obs"] (the last observation of a finished episode, not the next episode's
first one). Only terminal outcomes cut the bootstrap: the outcomes the env kind's OutcomeSpec
names truncations (a timeout, a horizon: `truncation_codes`) bootstrap.
The environment comes from its env kind (tram.contract.envs.EnvKind): its factory, its scaler,
its outcome spec (learning-curve rates per outcome label, truncations) and its observation
form: the Fig. 2 car-set network for "car_set", a plain MLP (`FlatNet`) for "flat". Paper D's
Oracle DQN is observation="oracle" (D.11), the DQN without intention observation="observed"
(D.12).

A kind of the family may replace the network, the learner, the replay memory and the agent it
saves (`Recipe`; Paper A's DRQN: its LSTM network, sequence learner and sequence replay) and
keep this loop. A learner or replay with `episodes_done(done)` is told after every step which
environments' episodes ended (a recurrent learner resets their acting state there).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tram.agents.dqn.agent import DQNAgent
from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.learner import DQNLearner
from tram.agents.dqn.members import build_group, member
from tram.agents.dqn.network import InputScaler, build_flat_network, build_network
from tram.agents.dqn.replay import ReplayBuffer
from tram.agents.dqn.schedules import LinearSchedule
from tram.agents.dqn.snapshot import Snapshot
from tram.contract.envs import EnvKind, OutcomeSpec, observation_dim
from tram.contract.rollout import EpisodeResults, evaluate

EnvFactory = Callable[[int, int, str], Any]  # (num_envs, seed, observation) -> vector env


@dataclass(frozen=True)
class Recipe:
    """The parts of a DQN-family training a kind may replace; each default is the DQN's."""

    #: (config, layout, n_actions) -> one network; None: the Fig. 2 CarSetNet (FlatNet for a
    #: flat observation). An env's own `make_network` hook (QPF's) still wins over it.
    network: Callable[[DQNConfig, Any, int], torch.nn.Module] | None = None
    #: (config, network group) -> the learner: `act`, `update(replay.sample(...))`, `online`
    learner: Callable[[DQNConfig, torch.nn.Module], DQNLearner] = DQNLearner
    #: (config, obs_dim, n_actions or None (no masks stored), members, num_envs) -> the replay
    #: memory: `add_batch`, `sample`, `state_dict`; None: ReplayBuffer(config.replay_size, ..)
    replay: Callable[[DQNConfig, int, int | None, int, int], Any] | None = None
    #: (network, config, observation, scaler=) -> the agent evaluated and saved (`save(path)`)
    agent: Callable[..., Any] = DQNAgent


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
    resumed_from: int = 0  # env step of the snapshot this training went on from (0: none)


def outcome_metrics(res: EpisodeResults, outcomes: OutcomeSpec) -> dict[str, float]:
    """Learning-curve metrics of one evaluation: outcome rates, mean return, mean success time."""
    out = {
        f"{name}_rate": float(np.mean(res.outcome == code)) for code, name in outcomes.codes.items()
    }
    out["mean_return"] = float(np.mean(res.episode_return))
    success = np.isin(res.outcome, outcomes.success_codes)
    out["success_time"] = float(np.mean(res.time[success])) if success.any() else float("nan")
    return out


def is_flat(env_kind: EnvKind, layout: Any) -> bool:
    """Whether the DQN sees `layout` as a plain vector (FlatNet): a "flat" env kind, or a car
    set without car slots or car features (which the car-set network cannot split)."""
    if env_kind.observation_form == "flat":
        return True
    return getattr(layout, "n_cars", 1) == 0 or getattr(layout, "car_features", 1) == 0


def split_done(
    terminated: np.ndarray, truncated: np.ndarray, infos: Sequence[dict], codes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(terminated, truncated) of one batch step (K, E), the truncations being the finished
    episodes whose info["outcome"] is one of the outcome spec's truncation `codes`; an env
    that reports no outcome keeps its own flags."""
    if not all("outcome" in i for i in infos):
        return terminated, truncated
    done = terminated | truncated
    truncated = done & np.isin(np.stack([np.asarray(i["outcome"]) for i in infos]), codes)
    return done & ~truncated, truncated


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
    snapshot: Snapshot | None = None,
    recipe: Recipe | None = None,
) -> TrainResult:
    """Train one DQN on `env_kind` with resolved `env_params`; deterministic given `seed`
    (torch, numpy and environment seeds). `env_factory` replaces the kind's factory (belief
    environments, toy environments in tests). A seed group of one (`train_group`)."""
    return train_group(
        config,
        env_kind,
        env_params,
        seeds=[seed],
        observation=observation,
        total_env_steps=total_env_steps,
        checkpoint_paths=[checkpoint_path],
        on_progress=on_progress,
        env_factory=env_factory,
        snapshot=snapshot,
        recipe=recipe,
    )[0]


def train_group(
    config: DQNConfig,
    env_kind: EnvKind,
    env_params: dict[str, Any] | None,
    *,
    seeds: Sequence[int],
    observation: str,
    total_env_steps: int,
    checkpoint_paths: Sequence[str | Path],
    on_progress: Callable[[int, int], None] | None = None,
    env_factory: EnvFactory | None = None,
    snapshot: Snapshot | None = None,
    recipe: Recipe | None = None,
) -> list[TrainResult]:
    """Train K DQNs that differ only in seed, as one network with a member axis
    (tram.agents.grouped): one forward, one backward and one Adam step serve all K.

    Member k has what a run of its own with seed seeds[k] has: its initial weights, its
    environments (seeded seeds[k]), its numpy generator (exploration and replay indices), its
    replay buffer, target network and epsilon schedule. So its result does not depend on the
    seeds beside it, up to float roundoff (tested). Returns one TrainResult per seed; each
    checkpoint is an ordinary single-network checkpoint. wall_time_s and timing are the group's.

    With `snapshot`, the loop's whole state is saved every `snapshot.every` env steps, and a
    snapshot of this very training (same config, seeds and budget) is resumed from: a training
    killed mid-way repeats at most one interval of work.
    """
    cfg = config
    recipe = recipe or Recipe()
    K = len(seeds)
    if K < 1 or len(checkpoint_paths) != K:
        raise ValueError(
            f"train_group needs one checkpoint path per seed, got "
            f"{len(checkpoint_paths)} for {K} seeds"
        )
    if cfg.drop_truncated and K > 1:  # the members share one replay position
        raise ValueError("drop_truncated trains one seed per execution: run without --seed-group")
    start_wall = time.perf_counter()
    # --- seeding: all randomness of member k flows from seeds[k] ---
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(seeds[0])  # only dropout draws from torch's global stream afterwards
    rngs = [np.random.default_rng(s) for s in seeds]
    make_env = env_factory or partial(
        env_kind.make_vec, env_params
    )  # (num_envs, seed, observation)

    # --- environments, network group, replay ---
    envs = [make_env(cfg.num_envs, s, observation) for s in seeds]
    env = envs[0]
    layout = env.layout
    flat = is_flat(env_kind, layout)
    obs_dim = observation_dim(layout)
    n_actions = int(env.single_action_space.n)
    truncation_codes = env_kind.outcomes.truncation_codes
    if cfg.normalize and env_kind.scaler is not None:
        scaler = env_kind.scaler(env_params, layout)
    elif flat:
        scaler = InputScaler.identity(obs_dim, 0, 0)
    else:
        scaler = InputScaler.identity(layout.ego_dim, layout.car_features, layout.n_cars)
    # An environment may bring its own network and scaler for a non-flat observation (QPF's
    # particle set, tram.agents.paper_d.belief_env.BeliefVecEnv): optional hooks, None keeps the defaults.
    hook = getattr(env, "make_network", None)

    def make_network():  # member k: built right after torch.manual_seed(seeds[k])
        if recipe.network is not None:
            network = recipe.network(cfg, layout, n_actions)
        elif flat:
            network = build_flat_network(cfg, obs_dim, n_actions)
        else:
            network = build_network(
                cfg, layout.ego_dim, layout.car_features, layout.n_cars, n_actions
            )
        return (hook(cfg, n_actions) if hook is not None else None) or network

    if hook is not None:
        scaler = env.make_scaler(env_params, cfg.normalize) or scaler
    learner = recipe.learner(cfg, build_group(make_network, seeds))
    stored_actions = n_actions if cfg.q_masking else None  # masks are stored for Q-masking
    if recipe.replay is not None:
        replay = recipe.replay(cfg, obs_dim, stored_actions, K, cfg.num_envs)
    else:
        replay = ReplayBuffer(cfg.replay_size, obs_dim, stored_actions, members=K)
    # told which episodes ended after every step (a recurrent learner's acting state)
    on_done = [f for f in (getattr(x, "episodes_done", None) for x in (learner, replay)) if f]
    # the same schedule for every member: they all step in lockstep
    epsilon = LinearSchedule(cfg.eps_start, cfg.eps_end, cfg.eps_decay_steps)
    eval_factory = lambda n: make_env(n, cfg.eval_seed, observation)  # fixed episodes

    def agent_of(k: int) -> DQNAgent:  # member k as a single-network agent (a copy of its weights)
        return recipe.agent(member(learner.online, k), cfg, observation, scaler=scaler)

    metrics: list[list[tuple[int, str, float]]] = [[] for _ in range(K)]
    timing = {"simulate": 0.0, "act": 0.0, "learn": 0.0, "store": 0.0, "evaluate": 0.0}
    env_steps = batch_steps = 0
    episodes = np.zeros(K, np.int64)
    grad_credit, losses, next_eval = 0.0, [], cfg.eval_every

    def run_evaluation(step: int) -> None:
        t = time.perf_counter()
        member_loss = np.mean(losses, axis=0) if losses else None
        losses.clear()
        for k in range(K):
            res = evaluate(agent_of(k), eval_factory, cfg.eval_episodes, batch_size=cfg.eval_batch)
            rows = metrics[k]
            for name, value in outcome_metrics(res, env_kind.outcomes).items():
                rows.append((step, name, value))
            rows.append((step, "epsilon", epsilon(step)))
            if member_loss is not None:
                rows.append((step, "loss", float(member_loss[k])))
            rows.append((step, "train_episodes", float(episodes[k])))
            # Wall time so far (evaluations included): learning curves against time, time to a goal.
            rows.append((step, "wall_time_s", time.perf_counter() - start_wall))
        timing["evaluate"] += time.perf_counter() - t

    def masks(infos, key: str, fallback: str | None = None):
        if not cfg.q_masking or infos[0].get(key, infos[0].get(fallback)) is None:
            return None
        return np.stack([np.asarray(i.get(key, i.get(fallback)), bool) for i in infos])

    # --- resume: the state of an earlier attempt of this very training, if it left one ---
    identity = {
        "config": cfg.to_dict(),
        "seeds": list(seeds),
        "observation": observation,
        "total_env_steps": int(total_env_steps),
    }
    resumed_from, next_snapshot = 0, None
    state = snapshot.load(identity) if snapshot is not None else None
    if state is not None:
        learner.online.load_state_dict(state["online"])
        learner.target.load_state_dict(state["target"])
        learner.optimizer.load_state_dict(state["optimizer"])
        learner.grad_steps = state["grad_steps"]
        replay.load_state_dict(state["replay"])
        for g, st in zip(rngs, state["rngs"], strict=True):
            g.bit_generator.state = st
        torch.set_rng_state(state["torch_rng"])
        env_steps, batch_steps = state["env_steps"], state["batch_steps"]
        episodes[:] = state["episodes"]
        grad_credit, next_eval = state["grad_credit"], state["next_eval"]
        losses.extend(state["losses"])
        for rows, saved in zip(metrics, state["metrics"], strict=True):
            rows.extend(saved)
        timing.update(state["timing"])
        start_wall -= state["wall_s"]  # wall time counts every attempt's work
        resumed_from = env_steps
    if snapshot is not None:
        next_snapshot = env_steps + snapshot.every

    def save_snapshot() -> None:
        snapshot.save(
            identity,
            {
                "online": learner.online.state_dict(),
                "target": learner.target.state_dict(),
                "optimizer": learner.optimizer.state_dict(),
                "grad_steps": learner.grad_steps,
                "replay": replay.state_dict(),
                "rngs": [g.bit_generator.state for g in rngs],
                "torch_rng": torch.get_rng_state(),
                "env_steps": env_steps,
                "batch_steps": batch_steps,
                "episodes": episodes.copy(),
                "grad_credit": grad_credit,
                "next_eval": next_eval,
                "losses": list(losses),
                "metrics": [list(m) for m in metrics],
                "timing": dict(timing),
                "wall_s": time.perf_counter() - start_wall,
            },
        )

    # Slot i starts episode i and finished slots take the next indices (the vector envs'
    # rule): a resumed member starts its next unused episodes, never a repeat of old ones.
    resets = [
        e.reset(seed=s, options={"episode_start": cfg.num_envs + int(n)})
        if state is not None
        else e.reset()
        for e, s, n in zip(envs, seeds, episodes, strict=True)
    ]
    obs_n = np.stack([scaler(o) for o, _ in resets])  # (K, E, D)
    mask = masks([i for _, i in resets], "action_mask")
    while env_steps < total_env_steps:
        # --- act: epsilon-greedy, each member on its own environments (Alg. 5 lines 7-11) ---
        t0 = time.perf_counter()
        actions = learner.act(obs_n, epsilon(env_steps), rngs, mask)
        # --- simulate (line 12) ---
        t1 = time.perf_counter()
        steps = [e.step(a) for e, a in zip(envs, actions)]
        obs, reward, terminated, truncated, infos = (list(x) for x in zip(*steps))
        # --- store (line 14): o' is the final observation where an episode ended ---
        t2 = time.perf_counter()
        next_n = np.stack([scaler(i["final_obs"]) for i in infos])
        # terminal or truncation as the env kind's outcome spec says (truncations bootstrap)
        terminated, truncated = split_done(
            np.asarray(terminated), np.asarray(truncated), infos, truncation_codes
        )
        # drop_truncated (Paper C §3.5): a timed-out episode's last transition is not stored
        keep = ~truncated[0] if cfg.drop_truncated else slice(None)
        stored_mask = masks(infos, "final_action_mask", "action_mask")
        replay.add_batch(
            obs_n[:, keep],
            actions[:, keep],
            np.asarray(reward)[:, keep],
            next_n[:, keep],
            terminated[:, keep],
            None if stored_mask is None else stored_mask[:, keep],
        )
        done = terminated | truncated
        for f in on_done:
            f(done)
        episodes += done.sum(1)
        obs_n = np.stack([n if not d.any() else scaler(o) for n, d, o in zip(next_n, done, obs)])
        mask = masks(infos, "action_mask")
        env_steps += cfg.num_envs
        batch_steps += 1
        # --- learn (lines 15-18): a fixed ratio of gradient steps per collected transition ---
        t3 = time.perf_counter()
        if env_steps >= cfg.learning_starts and batch_steps % cfg.train_every == 0:
            grad_credit += cfg.grad_steps_per_env_step * cfg.num_envs * cfg.train_every
            n_updates = int(grad_credit)
            grad_credit -= n_updates
            for _ in range(n_updates):
                losses.append(learner.update(replay.sample(cfg.batch_size, rngs)))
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
        if next_snapshot is not None and next_snapshot <= env_steps < total_env_steps:
            save_snapshot()
            next_snapshot += snapshot.every
    if not metrics[0] or metrics[0][-1][0] != env_steps:
        run_evaluation(env_steps)
    for e in envs:
        e.close()

    results = []
    wall = time.perf_counter() - start_wall
    for k, path in enumerate(checkpoint_paths):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        agent = agent_of(k)
        agent.save(path)
        results.append(
            TrainResult(
                checkpoint_path=path,
                agent=agent,
                metrics=metrics[k],
                wall_time_s=wall,
                env_steps=env_steps,
                grad_steps=learner.grad_steps,
                episodes=int(episodes[k]),
                timing=dict(timing),
                resumed_from=resumed_from,
            )
        )
    return results
