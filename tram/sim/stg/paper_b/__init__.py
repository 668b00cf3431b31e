"""Paper B's intersection: the STG simulator (tram/sim/stg) with ego driven by the MPC
planner of §4.1 (tram.control.mpc) or the sliding-mode controller of §4.2, Q-masking (§5.2),
the reward of §5.4 (eq. B.18) and the observation of eq. B.9; env kind `stg_b` (kind.py).

Public API: PaperBParams, PaperBSim (the array core), PaperBVecEnv, PaperBEnv, layout.
"""

from .core import PaperBSim, layout
from .env import PaperBEnv
from .params import PaperBParams
from .vector_env import PaperBVecEnv

__all__ = ["PaperBEnv", "PaperBParams", "PaperBSim", "PaperBVecEnv", "layout"]
