"""Paper A's short-term-goal controller (§3.2, eqs. A.1-A.4; Paper B §4.2, eqs. B.8a-e),
vectorised: every function takes numpy arrays of any (broadcastable) shape, a batch of
environments and their vehicles at once, and returns the acceleration request.

Coordinates. A position is a *distance to go*: how far a vehicle still is from a reference
point ahead of it (its crossing point, a stop line), positive before it and decreasing as it
drives (dp/dt = -v). Paper A §3.3 measures positions this way ("distance to a common reference
point, called crossing point"). For a vehicle e and its target t (a vehicle to keep a distance
to, or a stop line with v^t = 0):

    a_p  = K (v_set - v^e)                            (A.1, keep set speed)
    x1   = p^t + d - p^e,  x2 = v^t - v^e             (A.2; d: the distance to keep, 0 to stop)
    σ    = c1 x1 + c2 x2                              (A.3)
    a_sm = (-c1 x2 + μ sign σ) / c2                   (A.2)
    a    = min(a_sm, a_p), limited to [-a_max, a_max] (A.4; §6.1: 5 m/s^2)

Why these signs work: in distance-to-go coordinates dx1/dt = v^e - v^t = -x2, so with a^e =
a_sm, dσ/dt = -c1 x2 + c2 (a^t - a_sm) = c2 a^t - μ sign σ: σ reaches 0 whenever μ > |c2 a^t|
(the target's acceleration is the disturbance). On σ = 0, dx1/dt = (c1 / c2) x1, so x1 -> 0
(ego settles at distance d behind the target, or at the stop line) with time constant
-c2 / c1 if and only if c1 / c2 < 0: the thesis leaves c1, c2 open (§3.2, "calibration
parameters") and SlidingModeParams refuses a pair of equal signs. `phi` > 0 replaces sign σ by
the boundary layer sat(σ / phi) (the usual cure for chattering); phi = 0 is A.2 as printed.

`d` ("keep distance to vehicle N", §3.2) is the minimum distance the STG keeps: with d = 0 the
surface would bring ego to the target's own distance to go, i.e. beside it in the crossing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tram.validation import check_field_types

#: The request of a candidate that does not apply (no target vehicle, no stop line): A.4's
#: minimum ignores it.
NO_REQUEST = np.inf


@dataclass(frozen=True)
class SlidingModeParams:
    """Gains of eqs. A.1-A.4 (the thesis leaves all but a_max open; docs/assumptions.md)."""

    K: float = 0.5  # 1/s, proportional gain of keep set speed (A.1)
    c1: float = -0.4  # 1/s, surface slope (A.3); c1 / c2 < 0 (see the module docstring)
    c2: float = 1.0  # 1, surface weight of the speed error (A.2, A.3)
    mu: float = 5.0  # m/s^2, switching gain (A.2)
    phi: float = 1.0  # m/s, boundary layer of sign(σ): sat(σ / phi); 0 = sign itself
    a_max: float = 5.0  # m/s^2, |a| limit of every vehicle (Paper A §6.1, Paper B §5.3)

    def __post_init__(self) -> None:
        check_field_types(self)
        for name in ("K", "mu", "a_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.phi < 0:
            raise ValueError(f"phi must be >= 0 (0: the sign of eq. A.2), got {self.phi!r}")
        if self.c2 == 0:
            raise ValueError("c2 must be non-zero (eq. A.2 divides by it)")
        if not self.c1 / self.c2 < 0:
            raise ValueError(
                f"c1 must have the opposite sign of c2 (c1 / c2 < 0), got c1 = {self.c1!r}, "
                f"c2 = {self.c2!r}: with distance-to-go positions the sliding surface of eq. "
                "A.3 is stable only then"
            )

    @property
    def time_constant(self) -> float:
        """s, how fast x1 decays on the sliding surface: -c2 / c1."""
        return -self.c2 / self.c1

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> SlidingModeParams:
        d = dict(d or {})
        valid = [f.name for f in dataclasses.fields(cls)]
        for key in d:
            if key not in valid:
                raise ValueError(
                    f"unknown SlidingModeParams key {key!r}; valid keys: {', '.join(valid)}"
                )
        return cls(**d)


def keep_speed(v: np.ndarray, v_set: np.ndarray | float, K: float) -> np.ndarray:
    """Eq. A.1: a_p = K (v_set - v), the P-controller of "keep set speed"."""
    return K * (v_set - v)


def surface(x1: np.ndarray, x2: np.ndarray, c1: float, c2: float) -> np.ndarray:
    """Eq. A.3: σ = c1 x1 + c2 x2."""
    return c1 * x1 + c2 * x2


def switch(sigma: np.ndarray, phi: float) -> np.ndarray:
    """sign(σ) of eq. A.2 (phi = 0), or its boundary layer sat(σ / phi) (phi > 0)."""
    if phi == 0.0:
        return np.sign(sigma)
    return np.minimum(np.maximum(sigma * (1.0 / phi), -1.0), 1.0)


def sliding_mode(
    x1: np.ndarray, x2: np.ndarray, c1: float, c2: float, mu: float, phi: float = 0.0
) -> np.ndarray:
    """Eq. A.2: a_sm = (-c1 x2 + mu sign(σ(x1, x2))) / c2, σ of eq. A.3 (`switch` for phi)."""
    return (mu * switch(surface(x1, x2, c1, c2), phi) - c1 * x2) * (1.0 / c2)


def arbitrate(*requests: np.ndarray) -> np.ndarray:
    """Eq. A.4: the minimum of the acceleration requests (NO_REQUEST where one does not apply)."""
    out = requests[0]
    for r in requests[1:]:
        out = np.minimum(out, r)
    return out


def limit(a: np.ndarray, a_max: float) -> np.ndarray:
    """The request limited to [-a_max, a_max] (Paper A §6.1: 5 m/s^2 for every vehicle)."""
    return np.minimum(np.maximum(a, -a_max), a_max)


def keep_distance(
    p: np.ndarray,
    v: np.ndarray,
    p_target: np.ndarray,
    v_target: np.ndarray,
    distance: np.ndarray | float,
    v_set: np.ndarray | float,
    prm: SlidingModeParams,
) -> np.ndarray:
    """ "Keep distance to vehicle N" (§3.2): A.4 of A.1 and A.2 with x1 = p^t + d - p^e,
    x2 = v^t - v^e, limited to ±a_max. Positions are distances to go (module docstring)."""
    a_sm = sliding_mode(p_target + distance - p, v_target - v, prm.c1, prm.c2, prm.mu, prm.phi)
    return limit(arbitrate(a_sm, keep_speed(v, v_set, prm.K)), prm.a_max)


def stop_at(
    p: np.ndarray,
    v: np.ndarray,
    p_stop: np.ndarray | float,
    v_set: np.ndarray | float,
    prm: SlidingModeParams,
) -> np.ndarray:
    """ "Stop in front of intersection" (§3.2): the controller of A.4 with v^t = 0 and p^t the
    stop line (the start of the intersection), no distance kept."""
    return keep_distance(p, v, p_stop, 0.0, 0.0, v_set, prm)
