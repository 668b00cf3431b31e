"""The simulators, vectorised over a batch of environments: Paper D's in tram/sim/paper_d/,
Paper C's in tram/sim/paper_c/, the parts they share here (counter RNG, IDM terms, kinematics,
array state, observation layout and scaling, backend choice, gymnasium wrappers, the
reference-loop driver).

Public API (Paper D's simulator, and the shared layout): IntersectionParams, Outcome,
IntersectionVecEnv (native gymnasium VectorEnv), IntersectionEnv (single env),
ObservationLayout / split_observation, IntersectionSim (the array core), ReferenceVecEnv
(per-env Python loop, for tests and benchmarks).
The gymnasium ids ("tram/PaperD-Intersection-v0", ...) are registered by `import tram` from the
plug-ins' declarations (tram/sim/registration.py). Names load on first use, so that importing
tram.sim.registration (as `import tram` does) runs no simulator module.
"""

from __future__ import annotations

import importlib

from tram.plugins.paper_d import INTERSECTION_ID, OVERTAKE_ID

from .registration import register

_LAZY = {
    "IntersectionSim": ".paper_d.core",
    "IntersectionEnv": ".paper_d.env",
    "ObservationLayout": ".layout",
    "split_observation": ".layout",
    "Outcome": ".paper_d.outcomes",
    "IntersectionParams": ".paper_d.params",
    "ReferenceVecEnv": ".paper_d.reference",
    "IntersectionVecEnv": ".paper_d.vector_env",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "INTERSECTION_ID",
    "OVERTAKE_ID",
    "IntersectionEnv",
    "IntersectionParams",
    "IntersectionSim",
    "IntersectionVecEnv",
    "ObservationLayout",
    "Outcome",
    "ReferenceVecEnv",
    "register",
    "split_observation",
]
