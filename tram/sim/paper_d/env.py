"""Single-environment gymnasium wrapper: the batched simulator with a batch of one."""

from __future__ import annotations

from tram.sim.batch_env import BatchOfOneEnv

from .vector_env import IntersectionVecEnv


class IntersectionEnv(BatchOfOneEnv):
    """One Paper D intersection environment (no autoreset: call reset after an episode).

    IntersectionEnv(params=None, seed=0, observation="observed", backend="auto", **overrides).
    reset(seed=s) restarts the episode counter at 0; successive resets run episodes 0, 1, ...
    of that seed (options={"episode_index": k} runs episode k), so episode k here equals
    episode k of an IntersectionVecEnv with the same seed. info: outcome, outcome_label,
    episode_index, episode_time, episode_return, episode_steps, and oracle_obs, car_mask,
    car_id, intention of the returned observation.
    """

    vector_env = IntersectionVecEnv
