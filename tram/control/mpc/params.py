"""Parameters and the model of Paper B's MPC planner (§4.1, eqs. B.3-B.5; tuning §5.3-§5.4).

The vehicle is a triple integrator with jerk input (B.3): x = [p, v, a], u = j, discretised
exactly (zero-order hold on the jerk) at dt = 1 / 30 s, N = 100 steps (§5.4: a 3.3 s horizon).
Positions are *travelled distances* along ego's path from where ego is now (p_0 = 0 for the
bounds of `bounds.py`), so they increase as ego drives; a crossing point whose distance to go
is c lies at p = c. Values the thesis leaves open are marked "choice" and listed in
docs/assumptions.md ("Paper B").
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tram.validation import check_field_types

#: |value| at or above which a bound is "none": the batched solver skips it, the Parameter
#: problem gets Clarabel's infinity (problem.CLARABEL_INF; an inf Parameter value makes Clarabel
#: fail). 1e4 m (m/s, m/s^2, m/s^3) is out of reach of any 3.3 s plan.
BIG = 1e4

BOUND_RULES = ("per_car", "extreme")
ZONE_TESTS = ("grid", "swept")
STG_KINDS = ("take_way", "keep_speed", "give_way", "stop")


@dataclass(frozen=True)
class MPCParams:
    """Frozen planner parameters (thesis values where it gives them; units in comments)."""

    # --- discretisation and cost (§5.4, eq. B.17) --------------------------------------------
    dt: float = 1.0 / 30.0  # s, 30 Hz (§5.4)
    horizon: int = 100  # N (§5.4)
    q_p: float = 0.0  # Q = blockdiag(0, 1, 1) (B.17): position, velocity, acceleration
    q_v: float = 1.0
    q_a: float = 1.0
    r_j: float = 1.0  # R = 1 (B.17); S = 0 (B.17): no cross term
    #: terminal weight P of B.5a as a multiple of Q (the thesis gives no P; choice: P = Q)
    terminal_scale: float = 1.0

    # --- physical limits (B.5d) ---------------------------------------------------------------
    a_min: float = -5.0  # m/s^2, comfort bound of ego (§5.3: 5 m/s^2 both ways)
    a_max: float = 5.0
    v_min: float = 0.0  # m/s, no reversing (choice)
    v_max: float = math.inf  # m/s, none (choice: the reference keeps the speed)
    j_min: float = -math.inf  # m/s^3, none (choice: R penalises the jerk, no limit given)
    j_max: float = math.inf

    # --- collision avoidance (§4.1, B.6, B.7, following) -------------------------------------
    #: m, a car is "in the intersection" while its centre is within this of its crossing point
    #: (the threshold of §4.1, "e.g. the width of the intersecting area"); default: the STG
    #: simulator's conflict zone (car_length + car_width) / 2 = 3 m (choice)
    zone: float = 3.0
    #: when a car counts as in the intersection for B.6 / B.7: "grid" at the plan's times
    #: t_k alone (as §4.1 reads); "swept" also between them, so that the bounds hold in
    #: continuous time: take way bounds step k where the car is in the zone at any time in
    #: [t_{k-1}, t_{k+1}], give way keeps its bound through the first step after the car's
    #: last time in the zone (ego's p is monotone, so p_k bounds it on [t_{k-1}, t_k]). On the
    #: grid a car leaving (or entering) between t_k and t_{k+1} leaves ego free to enter the
    #: zone within that step, which the simulator's swept collision test counts (choice)
    zone_test: str = "grid"
    #: m, Delta of B.6 / B.7: ego's centre this far from the crossing point is clear of the
    #: intersecting area; (car_length + car_width) / 2 = 3 m, the least §4.1 allows (choice)
    delta: float = 3.0
    #: m, the distance "follow car j" keeps behind car j's projection onto ego's path
    #: (the STG simulator's follow_distance; choice)
    follow_distance: float = 8.0
    #: "per_car": each car's bound from its own crossing point; "extreme": B.6 / B.7 as
    #: printed, the farthest (take way) / nearest (give way) crossing point of all such cars
    bound_rule: str = "per_car"
    #: what the STG actions alpha_1 (keep set speed) and alpha_2 (stop) build: "take_way"
    #: (B.6) or "keep_speed" (no position bound); "give_way" (B.7) or "stop" (before the stop
    #: line all horizon). Choice: Paper B's take way / give way.
    keep_speed_kind: str = "take_way"
    stop_kind: str = "give_way"

    # --- comfort (§5.4) and fallback -----------------------------------------------------------
    comfort_qa: float = 1.0  # Q^a (§5.4)
    comfort_rj: float = 1.0  # R^j (§5.4)
    #: m/s^3, jerk that counts as the most uncomfortable in sigma (choice: the STG
    #: simulator's jerk scale j_max); p_comf is clipped to [0, 1] above it
    comfort_jerk: float = 10.0
    #: m/s^2 and m/s^3: the fallback plan brakes at this deceleration, reached at this jerk
    fallback_decel: float = 5.0
    fallback_jerk: float = 10.0

    # --- the batched interior-point solver (batched.py) ---------------------------------------
    #: cost per unit of violation of a state bound in the batched solver's elastic problem;
    #: it equals the hard problem wherever every multiplier of the hard problem is below it
    penalty: float = 1e7
    #: a plan whose largest state-bound violation exceeds this (m, m/s, m/s^2) is infeasible
    violation_tol: float = 1e-6
    max_iter: int = 60
    tol: float = 1e-9  # complementarity, primal residual and reduced gradient (scaled)

    def __post_init__(self) -> None:
        check_field_types(self)
        for name in ("dt", "zone", "follow_distance", "comfort_jerk", "fallback_decel"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("fallback_jerk", "penalty", "violation_tol", "tol"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.horizon < 2:
            raise ValueError(f"horizon must be >= 2, got {self.horizon!r}")
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be >= 1, got {self.max_iter!r}")
        for name in ("q_p", "q_v", "q_a", "terminal_scale", "delta", "comfort_qa", "comfort_rj"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.r_j > 0:
            raise ValueError(f"r_j must be positive (the plan is then unique), got {self.r_j!r}")
        for lo, hi in (("a_min", "a_max"), ("v_min", "v_max"), ("j_min", "j_max")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"{lo} must be < {hi}")
        if not self.a_min < 0 < self.a_max:
            raise ValueError("need a_min < 0 < a_max (the plan can hold its speed)")
        if self.zone_test not in ZONE_TESTS:
            raise ValueError(f"zone_test must be one of {ZONE_TESTS}, got {self.zone_test!r}")
        if self.bound_rule not in BOUND_RULES:
            raise ValueError(f"bound_rule must be one of {BOUND_RULES}, got {self.bound_rule!r}")
        if self.keep_speed_kind not in ("take_way", "keep_speed"):
            raise ValueError("keep_speed_kind must be 'take_way' or 'keep_speed'")
        if self.stop_kind not in ("give_way", "stop"):
            raise ValueError("stop_kind must be 'give_way' or 'stop'")

    # --- the model ---------------------------------------------------------------------------
    @property
    def A(self) -> np.ndarray:
        """Triple integrator, exact for a jerk held over dt (B.5c)."""
        h = self.dt
        return np.array([[1.0, h, h * h / 2.0], [0.0, 1.0, h], [0.0, 0.0, 1.0]])

    @property
    def B(self) -> np.ndarray:
        h = self.dt
        return np.array([h**3 / 6.0, h * h / 2.0, h])

    @property
    def times(self) -> np.ndarray:
        """s, t_k = k dt of the states x_1 .. x_N the bounds apply to, (N,)."""
        return self.dt * np.arange(1, self.horizon + 1)

    @property
    def stage_weights(self) -> np.ndarray:
        """(3, N) weights of (p, v, a) on x_1 .. x_N: Q, and P = terminal_scale Q on x_N."""
        w = np.repeat(np.array([[self.q_p], [self.q_v], [self.q_a]]), self.horizon, axis=1)
        w[:, -1] *= self.terminal_scale
        return w

    def limits(self) -> dict[str, float]:
        """The physical limits with "none" (+-inf) as +-BIG, as the Parameter problem takes them."""
        return {k: float(np.clip(getattr(self, k), -BIG, BIG)) for k in _LIMITS}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> MPCParams:
        d = dict(d or {})
        valid = [f.name for f in dataclasses.fields(cls)]
        for key in d:
            if key not in valid:
                raise ValueError(f"unknown MPCParams key {key!r}; valid keys: {', '.join(valid)}")
        return cls(**d)


_LIMITS = ("a_min", "a_max", "v_min", "v_max", "j_min", "j_max")
