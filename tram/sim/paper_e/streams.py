"""Counter-RNG stream tags of Paper E's simulators (tram.sim.rng): block 3, the `paperE`
plug-in's block (tram/plugins/paper_e.py), handed out by name by
`tram.contract.plugins.rng_tags`, never picked by hand.

Keyed by (seed, episode index); ``a`` = the decision step (Chain's slips) or 0, ``b`` = the
state component (initial states) or 0. The LQR stiffness of a task drawn from a task seed is
keyed by (task_seed, episode 0), ``b`` = the joint.
"""

from __future__ import annotations

from tram.contract.plugins import rng_tags

_TAGS = rng_tags(
    "paperE", 3, ("chain_slip", "cartpole_init", "lqr_init", "lqr_stiffness", "target")
)
T_E_CHAIN_SLIP = _TAGS["chain_slip"]  # whether a Chain decision slips (the other action)
T_E_CARTPOLE_INIT = _TAGS["cartpole_init"]  # CartPole's initial (x, x_dot, theta, theta_dot)
T_E_LQR_INIT = _TAGS["lqr_init"]  # LQR's initial positions (a direction on the sphere)
T_E_LQR_STIFFNESS = _TAGS["lqr_stiffness"]  # a task's joint stiffness from its task seed
#: a target task drawn from a run's seed: keyed by (seed, episode 0), a = the attempt
#: (rejection sampling), b = the component
T_E_TARGET = _TAGS["target"]
