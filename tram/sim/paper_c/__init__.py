"""Paper C intersection simulator (single and bidirectional crossings), vectorised over a batch.

Public API: PaperCParams, PaperCOutcome, PaperCVecEnv (native gymnasium VectorEnv), PaperCEnv
(single env), PaperCSim (the array core), PaperCReferenceVecEnv (per-env Python loop, for
tests and benchmarks), layout (ObservationLayout of eq. C.7).
"""

from .core import PaperCSim
from .env import PaperCEnv
from .observation import layout
from .outcomes import PaperCOutcome
from .params import PaperCParams
from .reference import PaperCReferenceVecEnv
from .vector_env import PaperCVecEnv

__all__ = [
    "PaperCEnv",
    "PaperCOutcome",
    "PaperCParams",
    "PaperCReferenceVecEnv",
    "PaperCSim",
    "PaperCVecEnv",
    "layout",
]
