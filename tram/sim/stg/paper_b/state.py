"""The batched state of Paper B's intersection: the STG state plus ego's current plan and the
per-episode counts of the MPC's statuses (arrays with leading batch axis E)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tram.sim.stg.state import STGState


@dataclass
class PaperBState(STGState):
    # ego's plan (MPC ego only; travelled distance, speed and acceleration at the plan's
    # 1/30 s grid from where ego was when it was solved), (E, N + 1), and the index of the
    # plan state ego is at
    plan_p: np.ndarray
    plan_v: np.ndarray
    plan_a: np.ndarray
    plan_k: np.ndarray  # int64, (E,)
    # per episode, (E,)
    infeasible_plans: np.ndarray  # int64, solves that came out INFEASIBLE (p_crash = 1)
    failed_plans: np.ndarray  # int64, solves whose solver failed (p_crash = 1 too)
    t_pred: np.ndarray  # s, when the first crash prediction of the episode came; nan: none yet

    @classmethod
    def empty_b(cls, num_envs: int, n_cars: int, horizon: int) -> PaperBState:
        base = STGState.empty(num_envs, n_cars)
        E, n = num_envs, horizon + 1
        return cls(
            **base.as_dict(),
            plan_p=np.zeros((E, n)),
            plan_v=np.zeros((E, n)),
            plan_a=np.zeros((E, n)),
            plan_k=np.zeros(E, dtype=np.int64),
            infeasible_plans=np.zeros(E, dtype=np.int64),
            failed_plans=np.zeros(E, dtype=np.int64),
            t_pred=np.full(E, np.nan),
        )
