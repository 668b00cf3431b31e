"""Single-environment gymnasium wrapper of Paper B's intersection: the batch of one."""

from __future__ import annotations

from tram.sim.batch_env import BatchOfOneEnv

from .vector_env import PaperBVecEnv


class PaperBEnv(BatchOfOneEnv):
    """One Paper B intersection (no autoreset), as STGEnv with PaperBVecEnv's parameters,
    observation (eq. B.9) and reward (§5.4); info adds infeasible_plans, failed_plans."""

    vector_env = PaperBVecEnv
