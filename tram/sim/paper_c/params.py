"""Parameters of the Paper C intersection simulator (single and bidirectional crossings).

Defaults come from Paper C, Sect. 3.1 and Table 1 (traffic, 25 Hz / 4 Hz), Sect. 3.2 (actions,
jerk and acceleration limits, reward), Sect. 3.3 (fallback action), Sect. 3.5 (tau_max) and
Sect. 4.2 (out-of-distribution speeds). Values the thesis leaves open are marked "choice" and
documented in docs/assumptions.md, section "Simulation (Paper C)".

Geometry (one dimension per lane, as Paper D's simulator). Every vehicle's position is the
distance from its *front bumper* to the near edge of the conflict zone of its lane with ego's
path ("start of the intersection", p^s); the crossing point is the zone's centre, so
p^c = p^s + lane_width / 2. Ego's position is measured to the zone of lane 0 (the first one it
crosses); lane l's zone starts `l * lane_width` further along ego's path.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tram.validation import check_field_types

GIVE_WAY_ZONES = ("next", "first")
SLOT_ORDERS = ("fixed", "distance")
OOD_SPEED_RANGE = (10.0, 20.0)  # m/s, Paper C Sect. 4.2 / Fig. 7


@dataclass(frozen=True)
class PaperCParams:
    """Frozen simulator parameters (thesis defaults; units in comments)."""

    # --- time (Sects. 3.1, 3.2, 3.5) -------------------------------------------------------
    dt_physics: float = 0.04  # s, simulator step (25 Hz) = the reward's delta tau
    # physics steps per decision, cycled (choice: 25 per 4 decisions = exactly 4 Hz)
    substep_pattern: tuple[int, ...] = (6, 6, 6, 7)
    time_limit: float = 20.0  # s, tau_max -> truncation, outcome "timeout"

    # --- scenario (Sect. 3.1, Fig. 1) --------------------------------------------------------
    p_bidirectional: float = 0.5  # probability of a bidirectional crossing per episode (choice)
    p_lane_bottom: float = 0.5  # bidirectional: probability a car comes from the bottom (choice)
    lane_width: float = 3.5  # m, conflict-zone length along each path (choice)
    goal_distance: float = 10.0  # m, goal = ego's front this far past the last crossing point

    # --- surrounding traffic (Table 1, Sect. 3.1) --------------------------------------------
    n_cars_min: int = 1  # N in {1, 2, 3, 4}, uniform per episode
    n_cars_max: int = 4
    n_obs_cars: int = 4  # car slots in the observation = follow-car actions
    car_p_min: float = 10.0  # m, initial p_o^c range (Table 1)
    car_p_max: float = 55.0
    v_desired_min: float = 8.0  # m/s, desired speed range v_d (Table 1); cars start at v_d (choice)
    v_desired_max: float = 12.0
    p_stop: float = 0.25  # probability that a car stops at the intersection (Sect. 3.1)
    road_exit: float = 20.0  # m past the crossing point where a car's road ends (choice)
    entry_distance: float = 55.0  # m before the crossing point where it re-enters (choice)
    redraw_stop_on_respawn: bool = True  # a moved-back car draws a new stop intention (choice)
    ood_speed: float | None = None  # m/s, every car's desired (and initial) speed (Sect. 4.2)

    # --- IDM (Sect. 3.1: time gap 1 s; the rest choice) --------------------------------------
    idm_a: float = 2.0  # m/s^2, IDM maximum acceleration (ego and cars)
    idm_b: float = 3.0  # m/s^2, IDM comfortable deceleration
    delta: float = 4.0  # IDM acceleration exponent
    d0: float = 2.0  # m, IDM minimum distance
    T_gap: float = 1.0  # s, IDM time gap t_d (Sect. 3.1)
    car_length: float = 4.0  # m, every vehicle, ego included
    b_max: float = 9.0  # m/s^2, physical braking limit of the cars (choice)
    gap_eps: float = 0.1  # m, smallest distance in the IDM interaction denominator

    # --- ego (Table 1, Sect. 3.2) ------------------------------------------------------------
    ego_p_min: float = 50.0  # m, initial p_e^c to the first crossing point (Table 1)
    ego_p_max: float = 60.0
    ego_v0: float = 10.0  # m/s, initial speed (Sect. 3.1)
    ego_v_desired: float = 12.0  # m/s, IDM desired speed of every action (choice)
    a_max: float = 5.0  # m/s^2, limit on |a| of the learner's actions (Sect. 3.2)
    j_max: float = 5.0  # m/s^3, limit on |jerk| of the learner's actions (Sect. 3.2)
    follow_time_gap: float = 0.5  # s, "follow car j" target when car j is behind (Sect. 3.2)
    give_way_zone: str = "next"  # give way stops before: "next" zone start ahead | "first" (choice)
    a_max_fallback: float = 10.0  # m/s^2, a_safe: give way, no jerk limit (Sect. 3.3)

    # --- observation (eq. C.7, Sect. 3.4) ----------------------------------------------------
    slot_order: str = "fixed"  # car slots: "fixed" (nearest at spawn first) | "distance" (choice)
    pos_scale: float = 80.0  # m, positions / pos_scale, clipped to [-1, 1] (choice)
    v_scale: float = 20.0  # m/s, speeds / v_scale
    a_scale: float = 10.0  # m/s^2, accelerations / a_scale

    # --- reward (Sect. 3.2) --------------------------------------------------------------------
    r_goal: float = 1.0
    r_collision: float = -1.0

    def __post_init__(self) -> None:
        check_field_types(self)
        object.__setattr__(self, "substep_pattern", tuple(int(n) for n in self.substep_pattern))
        if not self.substep_pattern or min(self.substep_pattern) < 1:
            raise ValueError("substep_pattern must be a non-empty list of positive integers")
        if self.dt_physics <= 0 or self.time_limit <= 0:
            raise ValueError("dt_physics and time_limit must be positive")
        if not 1 <= self.n_cars_min <= self.n_cars_max <= self.n_obs_cars:
            raise ValueError("need 1 <= n_cars_min <= n_cars_max <= n_obs_cars")
        if self.n_obs_cars > 15:
            raise ValueError("n_obs_cars must be <= 15 (car ids reserve 4 bits for the slot)")
        for lo, hi in [
            ("car_p_min", "car_p_max"),
            ("v_desired_min", "v_desired_max"),
            ("ego_p_min", "ego_p_max"),
        ]:
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"{lo} must be <= {hi}")
        if self.v_desired_min <= 0 or self.ego_v_desired <= 0:
            raise ValueError("desired speeds must be positive")
        spacing = self.car_length + self.d0
        if self.car_p_max - self.car_p_min < (self.n_cars_max - 1) * spacing:
            raise ValueError(
                "car_p_max - car_p_min too short for n_cars_max cars car_length + d0 apart"
            )
        if self.entry_distance <= -self.road_exit:
            raise ValueError("entry_distance must lie before the road's end (-road_exit)")
        for name in ("p_bidirectional", "p_lane_bottom", "p_stop"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1]")
        if self.give_way_zone not in GIVE_WAY_ZONES:
            raise ValueError(f"give_way_zone must be one of {GIVE_WAY_ZONES}")
        if self.slot_order not in SLOT_ORDERS:
            raise ValueError(f"slot_order must be one of {SLOT_ORDERS}")
        if self.ood_speed is not None:
            check_ood_speed(self.ood_speed)
        for name in ("a_max", "j_max", "a_max_fallback", "pos_scale", "v_scale", "a_scale"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")

    # --- derived quantities -------------------------------------------------------------
    @property
    def n_actions(self) -> int:
        """The learner's actions: take way, give way, follow car 1..n_obs_cars (Sect. 3.2)."""
        return 2 + self.n_obs_cars

    @property
    def fallback_action(self) -> int:
        """Index of a_safe (Sect. 3.3): one past the learner's actions."""
        return self.n_actions

    @property
    def max_substeps(self) -> int:
        return max(self.substep_pattern)

    @property
    def limit_substeps(self) -> int:
        """Physics steps in tau_max."""
        return round(self.time_limit / self.dt_physics)

    @property
    def zone_exit(self) -> float:
        """Position (m) at which a vehicle's rear leaves a conflict zone: -(W + L)."""
        return -(self.lane_width + self.car_length)

    # --- (de)serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["substep_pattern"] = list(self.substep_pattern)
        return d

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> PaperCParams:
        """Build from a mapping of overrides; unknown keys raise ValueError."""
        d = dict(d or {})
        valid = cls.field_names()
        for key in d:
            if key not in valid:
                raise ValueError(
                    f"unknown PaperCParams key {key!r}; valid keys: {', '.join(valid)}"
                )
        return cls(**d)

    def replace(self, **changes: Any) -> PaperCParams:
        return self.from_dict({**self.to_dict(), **changes})

    def with_ood_speed(self, speed: float) -> PaperCParams:
        """These params with every surrounding car's desired speed fixed at `speed` (Fig. 7)."""
        return self.replace(ood_speed=check_ood_speed(speed))


def check_ood_speed(speed: float) -> float:
    """`speed` as float if within OOD_SPEED_RANGE, else ValueError naming the range."""
    lo, hi = OOD_SPEED_RANGE
    v = float(speed)
    if not lo <= v <= hi:
        raise ValueError(
            f"ood_speed must be within [{lo:g}, {hi:g}] m/s (Paper C Fig. 7), got {v:g}"
        )
    return v
