"""Paper A's short-term-goal (STG) intersection, vectorised over a batch (Paper B reuses it):
single or double crossing, 1-4 cars with take-way, give-way or cautious intentions, and ego's
six short-term goals executed by the sliding-mode controller of tram.control.

Public API: STGParams, STGOutcome, STGVecEnv (native gymnasium VectorEnv), STGEnv (single
env), STGSim (the array core), STGReferenceVecEnv (per-env Python loop, for tests and
benchmarks), layout (ObservationLayout of eq. A.5).
"""

from .core import STGSim
from .env import STGEnv
from .observation import layout
from .outcomes import STGOutcome
from .params import STGParams
from .reference import STGReferenceVecEnv
from .vector_env import STGVecEnv

__all__ = [
    "STGEnv",
    "STGOutcome",
    "STGParams",
    "STGReferenceVecEnv",
    "STGSim",
    "STGVecEnv",
    "layout",
]
