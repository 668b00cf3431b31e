"""Single-environment gymnasium wrapper of the STG intersection: the batch of one."""

from __future__ import annotations

from tram.sim.batch_env import BatchOfOneEnv

from .vector_env import STGVecEnv


class STGEnv(BatchOfOneEnv):
    """One STG intersection (no autoreset: call reset after an episode).

    STGEnv(params=None, seed=0, observation="observed", backend="auto", **overrides).
    Actions: Discrete(6), keep set speed, stop in front of the intersection, keep distance to
    car 1-4. reset(seed=s) restarts the episode counter at 0; successive resets run episodes
    0, 1, ... of that seed (options={"episode_index": k} runs episode k), so episode k here
    equals episode k of an STGVecEnv with the same seed. info: outcome, outcome_label,
    episode_index, episode_time, episode_return, episode_steps, invalid_actions, and
    action_mask, car_mask, intention of the returned observation.
    """

    vector_env = STGVecEnv
