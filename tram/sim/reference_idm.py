"""Scalar IDM terms and the swept conflict-zone interval of the per-env Python references
(Paper D's and Paper C's): the same arithmetic as tram.sim.idm and tram.sim.kinematics, on
floats, one car at a time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any


def pow_delta(x: float, delta: float) -> float:
    if delta == 4.0:
        x2 = x * x
        return x2 * x2
    return x**delta


def idm_free(v: float, v_des: float, a_max: float, delta: float) -> float:
    """Eq. D.10 (1 / v_des as a factor, as in the vectorised code)."""
    return a_max * (1.0 - pow_delta(v * (1.0 / v_des), delta))


def idm_interaction(
    v: float, dv: float, d: float, a_max: float, alpha_b: float, d0: float, T_gap: float
) -> float:
    """Eq. D.9 (d* of D.8 with its dynamic part floored at 0)."""
    dyn = v * T_gap + v * dv * (1.0 / (2.0 * math.sqrt(a_max * alpha_b)))
    q = (d0 + max(dyn, 0.0)) / d
    return -a_max * (q * q)


def lead_car(cars: list, i: int, same_road: Callable[[Any], bool]) -> Any:
    """The nearest alive car ahead of cars[i] among those `same_road` accepts (at equal
    positions the lower slot is ahead), or None."""
    car, lead = cars[i], None
    for j, other in enumerate(cars):
        if j == i or not other.alive or not same_road(other):
            continue
        ahead = other.p < car.p or (other.p == car.p and j < i)
        if ahead and (lead is None or other.p >= lead.p):
            lead = other
    return lead


def lead_interaction(car: Any, lead: Any, a_max: float, alpha_b: float, prm: Any) -> float:
    """Eq. D.9 towards the car ahead (bumper gap floored at gap_eps); 0 without one."""
    if lead is None:
        return 0.0
    gap = max(car.p - lead.p - prm.car_length, prm.gap_eps)
    return idm_interaction(car.v, car.v - lead.v, gap, a_max, alpha_b, prm.d0, prm.T_gap)


def zone_interval(p0: float, p1: float, exit_: float) -> tuple[float, float]:
    """Fraction [lo, hi) of the substep in the conflict zone exit_ < p < 0 (empty when lo >= hi)."""
    dp = p0 - p1
    if dp > 0.0:
        return max(p0 / dp, 0.0), min((p0 - exit_) / dp, 1.0)
    if exit_ < p0 < 0.0:
        return 0.0, 1.0
    return 1.0, 0.0
