"""Run a batched agent on a batched environment until a number of episodes have finished.

Episodes are identified by their index: the environment seeds each from (run seed, episode
index), so the outcome of episode i does not depend on the batch size or slot that ran it.
Slots that run past the requested count are simply discarded.

Extra per-episode values (an env kind's `episode_values`, an agent's optional
`episode_values(done, info)` hook) are collected for each finished episode: the env reports
them in info["episode_values"] = {name: (E,) array} on the step an episode ends.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tram.contract.agent import Agent


@dataclass
class EpisodeResults:
    """One row per finished episode, as columns (sorted by episode index)."""

    index: np.ndarray  # int64
    outcome: np.ndarray  # int8, codes of the env kind's OutcomeSpec
    episode_return: np.ndarray  # float64
    steps: np.ndarray  # int64, decision steps
    time: np.ndarray  # float64, episode time at its end, in the env kind's time_unit (s, steps)
    wall_time_s: float = 0.0
    env_steps: int = 0
    #: extra per-episode values by name, float64 (NaN where an episode reported none)
    values: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.index.size)


def evaluate(
    agent: Agent,
    env_factory: Callable[[int], object],
    n_episodes: int,
    batch_size: int = 256,
    on_progress: Callable[[int], None] | None = None,
) -> EpisodeResults:
    """Roll `agent` out until episodes 0..n_episodes-1 have all finished.

    `env_factory(num_envs)` builds the native vector env (already seeded by the caller) for
    the agent's observation variant. The agent's actions go to the env as they are: (E,) ints
    or (E, m) floats, whatever its action space holds.
    """
    num_envs = max(1, min(batch_size, n_episodes))
    env = env_factory(num_envs)
    start = time.perf_counter()
    obs, info = env.reset()
    agent.reset(np.ones(num_envs, dtype=bool), obs, info)
    agent_values = getattr(agent, "episode_values", None)
    done_idx, done_out, done_ret, done_steps, done_time = [], [], [], [], []
    values: dict[str, np.ndarray] = {}  # name -> (n_episodes,), filled by episode index
    seen = np.zeros(n_episodes, dtype=bool)
    env_steps = 0
    while not seen.all():
        actions = agent.act(obs, info)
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
                reported = dict(info.get("episode_values") or {})
                if agent_values is not None:
                    reported.update(agent_values(finished, info) or {})
                for name, v in reported.items():
                    col = values.setdefault(name, np.full(n_episodes, np.nan))
                    col[idx[keep]] = np.asarray(v, np.float64)[sel]
                if on_progress is not None:
                    on_progress(int(keep.sum()))
            agent.reset(finished, obs, info)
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
        values=values,
    )
