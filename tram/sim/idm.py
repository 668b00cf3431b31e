"""Intelligent driver model terms (Paper D, section 2.2), vectorised over numpy arrays.

The functions broadcast over arrays of any shape and also accept Python floats.
"""

from __future__ import annotations

import numpy as np


def pow_delta(x, delta: float):
    """x**delta, with delta = 4 (Table 2) computed as two squarings (exact and fast)."""
    if delta == 4.0:
        x2 = x * x
        return x2 * x2
    return x**delta


def idm_free(v, v_des, a_max: float, delta: float):
    """Free-road acceleration, eq. D.10: a_max * (1 - (v / v_des)**delta)."""
    return idm_free_pre(v, 1.0 / v_des, a_max, delta)


def idm_free_pre(v, inv_v_des, a_max: float, delta: float):
    """Eq. D.10 with the per-car constant 1 / v_des precomputed (simulator hot path)."""
    return a_max * (1.0 - pow_delta(v * inv_v_des, delta))


def inv_two_sqrt_ab(a_max, alpha_b):
    """Per-car constant 1 / (2 sqrt(a_max * alpha_b)) of the desired gap d* (eq. D.8)."""
    return 1.0 / (2.0 * np.sqrt(a_max * alpha_b))


def desired_gap(v, dv, a_max, alpha_b, d0: float, T_gap: float):
    """Desired distance d*(v, dv) of eq. D.8: d0 + v*T_gap + v*dv / (2*sqrt(a_max*alpha_b)).

    As in Treiber's IDM the dynamic part is floored at 0 (d* >= d0), so a much faster leader
    never makes the follower brake.
    """
    return desired_gap_pre(v, dv, inv_two_sqrt_ab(a_max, alpha_b), d0, T_gap)


def desired_gap_pre(v, dv, inv_2sab, d0: float, T_gap: float):
    """d* with the per-car constant inv_2sab = 1 / (2 sqrt(a_max alpha_b)) precomputed."""
    return d0 + np.maximum(v * T_gap + v * dv * inv_2sab, 0.0)


def idm_interaction(v, dv, d, a_max, alpha_b, d0: float, T_gap: float):
    """Interaction acceleration, eq. D.9: -a_max * (d*(v, dv) / d)**2.

    v: own speed, dv = v - v_leader, d: bumper-to-bumper distance to the leader (or to the
    stop line, with v_leader = 0 so dv = v, for the yield behaviour of section 3.1).
    """
    return idm_interaction_pre(v, dv, d, a_max, inv_two_sqrt_ab(a_max, alpha_b), d0, T_gap)


def idm_interaction_pre(v, dv, d, a_max: float, inv_2sab, d0: float, T_gap: float):
    """Eq. D.9 with the per-car constant inv_2sab precomputed (simulator hot path)."""
    q = desired_gap_pre(v, dv, inv_2sab, d0, T_gap) / d
    return -a_max * (q * q)


def idm(v, dv, d, v_des, a_max, alpha_b, delta: float, d0: float, T_gap: float):
    """Full IDM acceleration, eq. D.8 = D.10 + D.9."""
    return idm_free(v, v_des, a_max, delta) + idm_interaction(v, dv, d, a_max, alpha_b, d0, T_gap)
