"""Counter-RNG stream tags of the belief agents' particle filter (tram.sim.rng): block 1 of
the `paperD` plug-in's counter-RNG blocks (tram/plugins/paper_d.py), handed out by name by
`tram.contract.plugins.rng_tags`, never picked by hand.

Keyed like the simulator by (filter seed, episode index); ``a`` = decision step within the
episode (updates since the episode's first observation), ``b`` = particle / car coordinate
(see tram.belief.particle_filter.draw_noise).
"""

from __future__ import annotations

from tram.contract.plugins import rng_tags

_TAGS = rng_tags(
    "paperD", 1, ("flip", "accel", "resample", "init_pv", "init_vdes", "init_ab", "init_order")
)
T_PF_FLIP = _TAGS["flip"]  # intention switch uniforms: the two 32-bit halves serve two cars
T_PF_ACCEL = _TAGS["accel"]  # acceleration noise: one Box-Muller pair serves two cars
T_PF_RESAMPLE = _TAGS["resample"]  # systematic-resampling offset (b = 0)
T_PF_INIT_PV = _TAGS["init_pv"]  # Algorithm 3: (position, velocity) normal pair of a new car
T_PF_INIT_VDES = _TAGS["init_vdes"]  # Algorithm 3: desired-speed uniform
T_PF_INIT_AB = _TAGS["init_ab"]  # Algorithm 3: alpha_b uniform
T_PF_INIT_ORDER = _TAGS["init_order"]  # Algorithm 3: uniform whose rank picks the take-way half
