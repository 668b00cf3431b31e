"""Gymnasium registration of every id the plug-ins declare (gymnasium.make / make_vec).

`import tram` registers them: the declarations are strings, so registering loads no simulator
(nor torch). A paper adds its ids to its plug-in's `gym_ids`.
"""

from __future__ import annotations

import gymnasium as gym

from tram.contract.plugins import GymId, gym_ids


def env_ids() -> tuple[GymId, ...]:
    return tuple(gym_ids())


def register() -> None:
    """Register every id the plug-ins declare (idempotent)."""
    for e in env_ids():
        if e.id not in gym.registry:
            gym.register(
                id=e.id,
                entry_point=e.entry_point,
                vector_entry_point=e.vector_entry_point,
                kwargs=dict(e.kwargs),
            )
