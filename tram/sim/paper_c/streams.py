"""Counter-RNG stream tags of Paper C's simulator (tram.sim.rng): block 2, the `paperC`
plug-in's counter-RNG block (tram/plugins/paper_c.py), handed out by name by
`tram.contract.plugins.rng_tags`, never picked by hand.

Keyed by (seed, episode index); ``a`` = car slot, ``b`` = generation (a car moved back to its
road's start is generation + 1), else 0.
"""

from __future__ import annotations

from tram.contract.plugins import rng_tags

_TAGS = rng_tags("paperC", 2, ("scenario", "ncars", "ego_p", "car_p", "lane", "vdes", "stop"))
T_C_SCENARIO = _TAGS["scenario"]  # single or bidirectional crossing
T_C_NCARS = _TAGS["ncars"]  # number of cars N
T_C_EGO_P = _TAGS["ego_p"]  # ego's initial distance
T_C_CAR_P = _TAGS["car_p"]  # a car's initial distance (uniform ranked within its lane)
T_C_LANE = _TAGS["lane"]  # a car's lane (top or bottom road) in the bidirectional crossing
T_C_VDES = _TAGS["vdes"]  # a car's desired speed
T_C_STOP = _TAGS["stop"]  # a car's intention to stop at the intersection
