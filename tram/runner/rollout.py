"""Run a batched agent on a batched environment until a number of episodes have finished.

Episodes are identified by their index: the environment seeds each from (run seed, episode
index), so the outcome of episode i does not depend on the batch size or slot that ran it.
Slots that run past the requested count are simply discarded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from tram.agents.base import Agent


@dataclass
class EpisodeResults:
    """One row per finished episode, as columns (sorted by episode index)."""

    index: np.ndarray  # int64
    outcome: np.ndarray  # int8, tram.sim.outcomes.Outcome codes
    episode_return: np.ndarray  # float64
    steps: np.ndarray  # int64, decision steps
    time: np.ndarray  # float64, seconds of simulated time at the end of the episode
    wall_time_s: float = 0.0
    env_steps: int = 0
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.index.size)


def observation_for(agent: Agent, obs: np.ndarray, info: dict) -> np.ndarray:
    """The observation an agent consumes: noisy (D.12) or the oracle's true state (D.11)."""
    if getattr(agent, "observation", "observed") == "oracle":
        return info["oracle_obs"]
    return obs


def evaluate(
    agent: Agent,
    env_factory: Callable[[int], object],
    n_episodes: int,
    batch_size: int = 256,
    on_progress: Callable[[int], None] | None = None,
) -> EpisodeResults:
    """Roll `agent` out until episodes 0..n_episodes-1 have all finished.

    `env_factory(num_envs)` builds the native vector env (already seeded by the caller).
    """
    num_envs = max(1, min(batch_size, n_episodes))
    env = env_factory(num_envs)
    start = time.perf_counter()
    obs, info = env.reset()
    agent.reset(np.ones(num_envs, dtype=bool), observation_for(agent, obs, info), info)
    done_idx, done_out, done_ret, done_steps, done_time = [], [], [], [], []
    seen = np.zeros(n_episodes, dtype=bool)
    env_steps = 0
    while not seen.all():
        actions = agent.act(observation_for(agent, obs, info), info)
        obs, _, terminated, truncated, info = env.step(actions)
        env_steps += num_envs
        finished = np.asarray(terminated | truncated)
        if finished.any():
            idx = np.asarray(info["episode_index"])[finished]
            keep = (idx < n_episodes) & ~seen[np.minimum(idx, n_episodes - 1)]
            if keep.any():
                sel = np.flatnonzero(finished)[keep]
                seen[idx[keep]] = True
                done_idx.append(idx[keep])
                done_out.append(np.asarray(info["outcome"])[sel])
                done_ret.append(np.asarray(info["episode_return"])[sel])
                done_steps.append(np.asarray(info["episode_steps"])[sel])
                done_time.append(np.asarray(info["episode_time"])[sel])
                if on_progress is not None:
                    on_progress(int(keep.sum()))
            agent.reset(finished, observation_for(agent, obs, info), info)
    env.close()
    order = np.argsort(np.concatenate(done_idx), kind="stable")
    cat = lambda parts, dt: np.concatenate(parts).astype(dt)[order]  # noqa: E731
    return EpisodeResults(
        index=cat(done_idx, np.int64),
        outcome=cat(done_out, np.int8),
        episode_return=cat(done_ret, np.float64),
        steps=cat(done_steps, np.int64),
        time=cat(done_time, np.float64),
        wall_time_s=time.perf_counter() - start,
        env_steps=env_steps,
    )
