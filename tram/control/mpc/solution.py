"""What a plan is (`MPCPlan`), its status codes, the fallback plan and p_comf (Paper B §5.4).

Infeasibility is information: a solve never raises on the solver's account. Every environment
gets a status (OPTIMAL, INFEASIBLE or FAILED) and a trajectory: the optimum where it is
OPTIMAL, else the fallback plan, maximum comfortable braking (`fallback_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .params import MPCParams

OPTIMAL, INFEASIBLE, FAILED = 0, 1, 2
STATUS_NAMES = ("optimal", "infeasible", "failed")


@dataclass
class MPCPlan:
    """Plans of E problems. States x_0 .. x_N, jerks u_0 .. u_{N-1}."""

    status: np.ndarray  # (E,) int8: OPTIMAL, INFEASIBLE or FAILED
    p: np.ndarray  # (E, N + 1) m, travelled distance (p[:, 0] the initial state's)
    v: np.ndarray  # (E, N + 1) m/s
    a: np.ndarray  # (E, N + 1) m/s^2
    j: np.ndarray  # (E, N) m/s^3, the jerk input; j[:, 0] is what the controller applies
    cost: np.ndarray  # (E,) objective of B.5a without the constant x_0 term; nan unless OPTIMAL
    #: (E,) largest violation of a state bound by the batched solver's elastic optimum
    #: (m, m/s or m/s^2; 0 when feasible); nan for the Clarabel reference
    violation: np.ndarray
    iterations: np.ndarray  # (E,) solver iterations

    @property
    def feasible(self) -> np.ndarray:
        return self.status == OPTIMAL

    @property
    def p_crash(self) -> np.ndarray:
        """Paper B §5.4: 1 where the problem is infeasible (or the solver failed), else 0."""
        return (self.status != OPTIMAL).astype(np.float64)

    def p_comf(self, prm: MPCParams) -> np.ndarray:
        """p_comf of §5.4 for the plans as they are (the fallback where not OPTIMAL)."""
        return p_comf(self.a, self.j, prm)


def comfort_sigma(prm: MPCParams) -> float:
    """sigma of §5.4 (p_comf in [0, 1]): the sum at |a| = a_max on every state and |j| =
    comfort_jerk on every input, over N: Q^a a_max^2 (N + 1) / N + R^j comfort_jerk^2."""
    a_top = max(-prm.a_min, prm.a_max)
    n = prm.horizon
    return prm.comfort_qa * a_top**2 * (n + 1) / n + prm.comfort_rj * prm.comfort_jerk**2


def p_comf(a: np.ndarray, j: np.ndarray, prm: MPCParams) -> np.ndarray:
    """§5.4: (1 / (sigma N)) (sum_{k<N} Q^a a_k^2 + R^j j_k^2 + Q^a a_N^2), clipped to [0, 1]
    (a plan whose jerk exceeds comfort_jerk could pass 1). a (E, N + 1), j (E, N) -> (E,)."""
    n = prm.horizon
    total = prm.comfort_qa * np.sum(a * a, axis=-1) + prm.comfort_rj * np.sum(j * j, axis=-1)
    return np.minimum(total / (comfort_sigma(prm) * n), 1.0)


def plan_cost(p, v, a, j, v_ref, prm: MPCParams) -> np.ndarray:
    """B.5a for states x_1..x_N (the x_0 term is a constant) with the references of §4.1:
    v_ref, a_ref = j_ref = 0 and p_ref_k = p_0 + t_k v_ref_k (a constant-velocity trajectory)."""
    w = prm.stage_weights
    p_ref = p[:, :1] + prm.times * v_ref
    return (
        np.sum(w[0] * (p[:, 1:] - p_ref) ** 2, axis=-1)
        + np.sum(w[1] * (v[:, 1:] - v_ref) ** 2, axis=-1)
        + np.sum(w[2] * a[:, 1:] ** 2, axis=-1)
        + prm.r_j * np.sum(j * j, axis=-1)
    )


def rollout(x0: np.ndarray, j: np.ndarray, prm: MPCParams) -> tuple[np.ndarray, ...]:
    """States of jerks j (E, N) from x0 (E, 3) under B.5c: (p, v, a), each (E, N + 1)."""
    E, n = j.shape
    h = prm.dt
    a = np.empty((E, n + 1))
    v = np.empty((E, n + 1))
    p = np.empty((E, n + 1))
    p[:, 0], v[:, 0], a[:, 0] = x0[:, 0], x0[:, 1], x0[:, 2]
    for k in range(n):  # N steps of (E,) arrays; the exact triple integrator
        jk = j[:, k]
        p[:, k + 1] = p[:, k] + h * v[:, k] + h * h / 2 * a[:, k] + h**3 / 6 * jk
        v[:, k + 1] = v[:, k] + h * a[:, k] + h * h / 2 * jk
        a[:, k + 1] = a[:, k] + h * jk
    return p, v, a


def fallback_plan(x0: np.ndarray, prm: MPCParams) -> tuple[np.ndarray, ...]:
    """`fallback_plan_reference`'s plan (the same arithmetic, compiled: one loop over the
    instances and the horizon instead of N numpy steps over the batch, which cost as much as
    the solver in a simulator's re-plan). Returns (p, v, a, j) as `rollout`."""
    x0 = np.ascontiguousarray(np.atleast_2d(x0), dtype=np.float64)
    E, n = x0.shape[0], prm.horizon
    p, v, a = (np.empty((E, n + 1)) for _ in range(3))
    _fallback_lanes(x0, n, prm.dt, prm.fallback_jerk, prm.fallback_decel, p, v, a)
    return p, v, a, np.diff(a, axis=1) / prm.dt


@numba.njit(cache=True)
def _fallback_lanes(x0, n, h, jmax, dec, p, v, a):  # pragma: no cover - compiled
    for e in range(x0.shape[0]):
        p[e, 0], v[e, 0], a[e, 0] = x0[e, 0], max(x0[e, 1], 0.0), x0[e, 2]
        for k in range(n):
            pk, vk, ak = p[e, k], v[e, k], a[e, k]
            toward = min(max((-dec - ak) / h, -jmax), jmax)
            lift = ak * ak / (2.0 * max(vk, 1e-12)) if ak < 0 else 0.0
            jk = lift if lift >= jmax else toward
            if not vk > 0:
                jk = -ak / h
            p1 = pk + h * vk + h * h / 2 * ak + h**3 / 6 * jk
            v1 = vk + h * ak + h * h / 2 * jk
            a1 = ak + h * jk
            if v1 < 0:
                p[e, k + 1], v[e, k + 1], a[e, k + 1] = pk + h * vk / 2, 0.0, 0.0
            else:
                p[e, k + 1], v[e, k + 1] = p1, v1
                a[e, k + 1] = 0.0 if vk <= 0 else a1


def fallback_plan_reference(x0: np.ndarray, prm: MPCParams) -> tuple[np.ndarray, ...]:
    """Maximum comfortable braking from x0 (E, 3), the plan of an INFEASIBLE or FAILED solve:
    the acceleration moves to -fallback_decel at fallback_jerk, and is lifted back towards 0
    with the constant jerk a^2 / (2 v) that brings speed and acceleration to 0 together once
    that jerk reaches fallback_jerk; at rest it stays at rest. Returns (p, v, a, j) as
    `rollout`. B.5c holds at every step but the one where the speed would pass 0: that step
    ends at rest (v = a = 0, p advanced by v dt / 2), as the simulator floors speeds at 0."""
    E = x0.shape[0]
    n, h = prm.horizon, prm.dt
    jmax, dec = prm.fallback_jerk, prm.fallback_decel
    p = np.empty((E, n + 1))
    v = np.empty((E, n + 1))
    a = np.empty((E, n + 1))
    p[:, 0], v[:, 0], a[:, 0] = x0[:, 0], np.maximum(x0[:, 1], 0.0), x0[:, 2]
    for k in range(n):  # N steps of (E,) arrays
        pk, vk, ak = p[:, k], v[:, k], a[:, k]
        toward = np.clip((-dec - ak) / h, -jmax, jmax)
        lift = np.where(ak < 0, ak * ak / (2.0 * np.maximum(vk, 1e-12)), 0.0)
        jk = np.where(lift >= jmax, lift, toward)
        jk = np.where(vk > 0, jk, -ak / h)  # at rest: acceleration back to 0
        p1 = pk + h * vk + h * h / 2 * ak + h**3 / 6 * jk
        v1 = vk + h * ak + h * h / 2 * jk
        a1 = ak + h * jk
        stops = v1 < 0
        p[:, k + 1] = np.where(stops, pk + h * vk / 2, p1)
        v[:, k + 1] = np.where(stops, 0.0, v1)
        a[:, k + 1] = np.where(stops | (vk <= 0), 0.0, a1)
    return p, v, a, np.diff(a, axis=1) / h
