"""Counter-RNG stream tags of Paper D's simulator (tram.sim.rng): block 0 of the `paperD`
plug-in's counter-RNG blocks (tram/plugins/paper_d.py), handed out by name by
`tram.contract.plugins.rng_tags`, never picked by hand.

Keyed by (run seed, episode index). For car quantities ``a`` is the car slot and ``b`` its
spawn generation; for observation noise and the rules drawn per decision step ``a`` is the
decision step and ``b`` the car slot. Tag 0 of the block stays unused (the tags were 1-10
before they were reserved per plug-in; runs and tests pin their draws).
"""

from __future__ import annotations

from tram.contract.plugins import rng_tags

_TAGS = rng_tags(
    "paperD",
    0,
    ("init_p", "v0", "vdes", "alpha_b", "yield", "delay", "conflict", "noise", "switch", "accel"),
    first=1,
)
T_INIT_P = _TAGS["init_p"]  # initial position
T_V0 = _TAGS["v0"]  # initial speed
T_VDES = _TAGS["vdes"]  # desired speed
T_ALPHA_B = _TAGS["alpha_b"]  # IDM deceleration parameter
T_YIELD = _TAGS["yield"]  # intention
T_DELAY = _TAGS["delay"]  # respawn delay before this generation enters
T_CONFLICT = _TAGS["conflict"]  # which initial car is the conflict car
T_NOISE = _TAGS["noise"]  # observation noise (D.13, D.14): one hash gives the (p, v) pair
# rules of the simulated cars drawn per decision step: ``a`` = decision step, ``b`` = car slot
T_SWITCH = _TAGS["switch"]  # intention switch uniform (intention_switch)
T_ACCEL = _TAGS["accel"]  # acceleration noise: the high half's normal by inversion (accel_noise)
