"""Many networks per operation: K runs' networks stacked on a leading member axis.

Small networks on a CPU are bound by per-operation overhead, so the K seeds of a seed group and
the K members of Paper C's ensemble are one network with a member axis (`members.stack`), one
forward, one backward and one Adam step for all K (`tram.agents.dqn.DQNLearner` takes either).
"""

from tram.agents.dqn.members import build_group, member, stack
from tram.agents.grouped.bootstrap import BootstrapReplay
from tram.agents.grouped.rpf import (
    RandomizedPrior,
    RPFConfig,
    build_ensemble,
    draw_acting_members,
    ensemble_q,
    member_seeds,
    paper_c_config,
    thompson_actions,
)

__all__ = [
    "BootstrapReplay",
    "RPFConfig",
    "RandomizedPrior",
    "build_ensemble",
    "build_group",
    "draw_acting_members",
    "ensemble_q",
    "member",
    "member_seeds",
    "paper_c_config",
    "stack",
    "thompson_actions",
]
