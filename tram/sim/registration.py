"""Every gymnasium id tram registers, in one table (gymnasium.make / gymnasium.make_vec).

`import tram` registers them: this module imports gymnasium and nothing else of tram, and
entry points are strings, so registering loads no simulator (nor torch). A new env kind adds
its ids to `ENV_IDS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

INTERSECTION_ID = "tram/PaperD-Intersection-v0"
OVERTAKE_ID = "tram/PaperD-Overtake-v0"
PAPER_C_ID = "tram/PaperC-Intersection-v0"  # single or bidirectional crossing (Paper C)


@dataclass(frozen=True)
class EnvId:
    """One registered id: single-env and native-batch entry points ("module:Class")."""

    id: str
    entry_point: str
    vector_entry_point: str
    kwargs: dict[str, Any] = field(default_factory=dict)


_PAPER_D = (
    "tram.sim.paper_d.env:IntersectionEnv",
    "tram.sim.paper_d.vector_env:IntersectionVecEnv",
)
_PAPER_C = ("tram.sim.paper_c.env:PaperCEnv", "tram.sim.paper_c.vector_env:PaperCVecEnv")

ENV_IDS: tuple[EnvId, ...] = (
    EnvId(INTERSECTION_ID, *_PAPER_D),
    EnvId(OVERTAKE_ID, *_PAPER_D, kwargs={"params": {"overtake": True}}),
    EnvId(PAPER_C_ID, *_PAPER_C),
)


def register() -> None:
    """Register every id of `ENV_IDS` (idempotent)."""
    for e in ENV_IDS:
        if e.id not in gym.registry:
            gym.register(
                id=e.id,
                entry_point=e.entry_point,
                vector_entry_point=e.vector_entry_point,
                kwargs=dict(e.kwargs),
            )
