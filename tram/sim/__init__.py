"""Paper D intersection simulator, vectorised over a batch of environments.

Public API: IntersectionParams, Outcome, IntersectionVecEnv (native gymnasium VectorEnv),
IntersectionEnv (single env), ObservationLayout / split_observation, IntersectionSim (the
array core), ReferenceVecEnv (per-env Python loop, for tests and benchmarks).
Importing this package registers "tram/PaperD-Intersection-v0" and "tram/PaperD-Overtake-v0".
"""

from .core import IntersectionSim
from .env import IntersectionEnv
from .observation import ObservationLayout, split_observation
from .outcomes import Outcome
from .params import IntersectionParams
from .reference import ReferenceVecEnv
from .registration import INTERSECTION_ID, OVERTAKE_ID, register
from .vector_env import IntersectionVecEnv

register()

__all__ = [
    "INTERSECTION_ID", "OVERTAKE_ID", "IntersectionEnv", "IntersectionParams", "IntersectionSim",
    "IntersectionVecEnv", "ObservationLayout", "Outcome", "ReferenceVecEnv", "register",
    "split_observation",
]
