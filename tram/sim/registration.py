"""Gymnasium ids of the Paper D intersection (gymnasium.make / gymnasium.make_vec)."""

from __future__ import annotations

import gymnasium as gym

INTERSECTION_ID = "tram/PaperD-Intersection-v0"
OVERTAKE_ID = "tram/PaperD-Overtake-v0"

_ENTRY = "tram.sim.env:IntersectionEnv"
_VECTOR_ENTRY = "tram.sim.vector_env:IntersectionVecEnv"


def register() -> None:
    """Register both ids (idempotent)."""
    for env_id, kwargs in ((INTERSECTION_ID, {}), (OVERTAKE_ID, {"params": {"overtake": True}})):
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=_ENTRY, vector_entry_point=_VECTOR_ENTRY, kwargs=kwargs)
