"""Belief-state layer of Paper D: the joint particle filter (sec. 3.2, Algorithms 3-4) and the
belief read-outs used by QPF, QID, QMDP and QMDP-IE (sec. 3.3)."""

from .params import FilterParams
from .particle_filter import (
    BeliefState,
    ParticleFilter,
    StepNoise,
    associate,
    draw_noise,
    episode_of,
    intention_marginal,
    particle_states,
    update_numpy,
)

__all__ = [
    "BeliefState",
    "FilterParams",
    "ParticleFilter",
    "StepNoise",
    "associate",
    "draw_noise",
    "episode_of",
    "intention_marginal",
    "particle_states",
    "update_numpy",
]
