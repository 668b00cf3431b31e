"""Compiled (numba) helpers shared by the simulators' kernels: the IDM terms of eqs. D.9-D.10
and the swept conflict-zone interval, scalar versions of tram.sim.idm and
tram.sim.kinematics.zone_interval with the same floating-point operations.

Every helper is inlined into the kernel that calls it. Importing this module raises ImportError
without numba (the kernels' modules then fail to import and the simulators fall back to numpy).
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, inline="always", error_model="numpy")
def pow_delta(x, delta):
    if delta == 4.0:
        x2 = x * x
        return x2 * x2
    return x**delta


@numba.njit(cache=True, inline="always", error_model="numpy")
def idm_free(v, inv_vdes, a_max, delta):  # eq. D.10, inv_vdes = 1 / v_des
    return a_max * (1.0 - pow_delta(v * inv_vdes, delta))


@numba.njit(cache=True, inline="always", error_model="numpy")
def idm_inter(v, dv, d, a_max, k, d0, T_gap):  # eq. D.9, k = 1 / (2 sqrt(a_max alpha_b))
    dyn = v * T_gap + v * dv * k
    q = (d0 + max(dyn, 0.0)) / d
    return -a_max * (q * q)


@numba.njit(cache=True, inline="always", error_model="numpy")
def zone_interval(p0, p1, ex):
    """Fraction [lo, hi) of the substep in the conflict zone ex < p < 0 (empty when lo >= hi)."""
    dp = p0 - p1
    if dp > 0.0:
        return max(p0 / dp, 0.0), min((p0 - ex) / dp, 1.0)
    if p0 > ex and p0 < 0.0:
        return 0.0, 1.0
    return 1.0, 0.0
