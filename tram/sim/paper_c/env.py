"""Single-environment gymnasium wrapper of the Paper C intersection: the batch of one."""

from __future__ import annotations

from typing import Any

from tram.sim.batch_env import BatchOfOneEnv

from .vector_env import PaperCVecEnv


class PaperCEnv(BatchOfOneEnv):
    """One Paper C intersection (no autoreset: call reset after an episode).

    PaperCEnv(params=None, seed=0, observation="observed", backend="auto", **overrides).
    Actions: the learner's Discrete(6) (take way, give way, follow car 1-4), and
    `fallback_action` = 6 for a_safe, accepted by step although outside action_space.
    reset(seed=s) restarts the episode counter at 0; successive resets run episodes 0, 1, ...
    of that seed (options={"episode_index": k} runs episode k), so episode k here equals
    episode k of a PaperCVecEnv with the same seed. info: outcome, outcome_label,
    episode_index, episode_time, episode_return, episode_steps, fallback_steps, and
    action_mask, car_mask, stopping, bidirectional of the returned observation.
    """

    vector_env = PaperCVecEnv

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.fallback_action = self.params.fallback_action
