"""Vehicle kinematics shared by the simulators (numpy, any array shape): the integration step
of eq. D.7 and the swept conflict-zone interval of the collision tests."""

from __future__ import annotations

import numpy as np


def integrate(p: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float):
    """Eq. D.7 over one substep (ballistic/trapezoidal): v' = max(v + a dt, 0),
    p' = p - (v + v') dt / 2 (positions count down towards the intersection)."""
    v1 = np.maximum(v + a * dt, 0.0)
    return p - 0.5 * (v + v1) * dt, v1


def zone_interval(p0: np.ndarray, p1: np.ndarray, exit_: float):
    """Fraction [lo, hi) of a substep during which a vehicle moving linearly from p0 to p1
    occupies the conflict zone, i.e. exit_ < p < 0. Empty when lo >= hi."""
    dp = p0 - p1
    moving = dp > 0.0
    safe = np.where(moving, dp, 1.0)
    inside0 = (p0 > exit_) & (p0 < 0.0)
    s_in = np.where(moving, p0 / safe, np.where(inside0, 0.0, 1.0))
    s_out = np.where(moving, (p0 - exit_) / safe, np.where(inside0, 1.0, 0.0))
    return np.maximum(s_in, 0.0), np.minimum(s_out, 1.0)
