"""Counter-RNG stream tags of the STG intersection (tram.sim.rng): block 4, the `paperA`
plug-in's counter-RNG block (tram/plugins/paper_a.py), handed out by name by
`tram.contract.plugins.rng_tags`, never picked by hand.

Keyed by (seed, episode index); ``a`` = car slot for car quantities, else 0; ``b`` = 0.
"""

from __future__ import annotations

from tram.contract.plugins import rng_tags

_TAGS = rng_tags(
    "paperA", 4, ("ncars", "ego_p", "ego_v", "car_road", "car_p", "car_v", "intention")
)
T_A_NCARS = _TAGS["ncars"]  # number of cars N
T_A_EGO_P = _TAGS["ego_p"]  # ego's initial distance to the first crossing point
T_A_EGO_V = _TAGS["ego_v"]  # ego's initial speed
T_A_CAR_ROAD = _TAGS["car_road"]  # a car's road (first or second crossing) in the double one
T_A_CAR_P = _TAGS["car_p"]  # a car's initial distance (uniform, ranked within its road)
T_A_CAR_V = _TAGS["car_v"]  # a car's initial (and set) speed
T_A_INTENTION = _TAGS["intention"]  # a car's intention: take way, give way or cautious
