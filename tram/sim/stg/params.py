"""Parameters of Paper A's short-term-goal (STG) intersection (Paper B reuses it).

Defaults come from Paper A §3.2 (actions), §3.3 (observation A.5), §6.1 (1-4 cars, three
intentions, 5 m/s^2), §6.2 (rewards) and Paper B §5.3 (spawn v0 in [10, 30] m/s, p0 in
[10, 55] m, cars 2 m x 4 m, d_cross in {4, 8, 12, 25, 30, 40} m) and §5.4 (tau_m = 25 s).
Values the thesis leaves open are marked "choice" and recorded in docs/assumptions.md, section
"Paper A: the STG intersection and its controller (issue 18 item 1)".

Geometry (one dimension per road). Ego drives a main road that crosses `crossings` (1 or 2)
perpendicular roads; crossing point k lies k * d_cross further along ego's path than the first
one. Every position is the distance to go from a vehicle's *centre* to the crossing point of its
road with ego's path (positive before it), ego's to the first crossing point; car i drives on
road `lane` in {0, 1} and meets ego at crossing point `lane`. Two vehicles overlap at a crossing
(a collision) while both centres are within (car_length + car_width) / 2 of its crossing point;
the start of the intersection, where give way stops, is (lane_width + car_length) / 2 before
it (the front bumper at the crossing road's edge).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tram.control import SlidingModeParams
from tram.validation import check_field_types

INVALID_ACTION_MODES = ("penalty", "mask")  # Paper A: reward -1 and keep set speed | Paper B
N_INTENTIONS = 3  # take way, give way, cautious (Paper A §6.1, Paper B §4.3)


@dataclass(frozen=True)
class STGParams:
    """Frozen simulator parameters (thesis defaults; units in comments)."""

    # --- time (Paper B §5.4; the rest choice) ----------------------------------------------
    dt_physics: float = 0.1  # s, physics and controller step (choice)
    substeps: int = 2  # physics steps per decision: a decision every 0.2 s (choice)
    time_limit: float = 25.0  # s, tau_m (Paper B §5.4) -> truncation, outcome "timeout"

    # --- intersection (Paper B §5.3, Fig. 5) -------------------------------------------------
    crossings: int = 1  # 1: single crossing, 2: double crossing (Paper B Fig. 5)
    d_cross: float = 12.0  # m, between the two crossing points along ego's path (§5.3)
    lane_width: float = 3.5  # m, width of a crossing road's lane (choice)
    car_length: float = 4.0  # m, every vehicle (Paper B §5.3)
    car_width: float = 2.0  # m, every vehicle (Paper B §5.3)
    goal_distance: float = 10.0  # m, success: ego's centre this far past the last crossing point

    # --- surrounding traffic (Paper A §6.1, Paper B §4.3, §5.3) ------------------------------
    n_cars_min: int = 1  # number of cars, uniform in [n_cars_min, n_cars_max] per episode
    n_cars_max: int = 4
    n_obs_cars: int = 4  # car slots in the observation = keep-distance actions (Paper A: 4)
    car_p_min: float = 10.0  # m, initial distance to its crossing point (Paper B §5.3)
    car_p_max: float = 55.0
    car_v_min: float = 10.0  # m/s, initial speed, also the car's set speed (choice)
    car_v_max: float = 30.0
    intention_weights: tuple[float, ...] = (1.0, 1.0, 1.0)  # take way, give way, cautious
    p_second_road: float = 0.5  # double crossing: probability a car drives the second road
    lane_distance: float = 8.0  # m, centre distance a car keeps behind the car ahead (A.2's d)
    cautious_ratio: float = 0.4  # a cautious car slows to this fraction of its set speed

    # --- ego (Paper A §3.2, Paper B §5.3) ----------------------------------------------------
    ego_p_min: float = 10.0  # m, initial distance to the first crossing point (Paper B §5.3)
    ego_p_max: float = 55.0
    ego_v_min: float = 10.0  # m/s, initial speed (Paper B §5.3)
    ego_v_max: float = 30.0
    #: add ego's braking distance v0^2 / (2 a_max) to its drawn p0, so that every episode leaves
    #: room to stop before the intersection (False: Paper B §5.3's ranges as they are, where
    #: that holds for only a third of the spawns; docs/results/paperA-quick.md)
    ego_room_to_stop: bool = False
    v_max: float = 30.0  # m/s, ego's set speed of A.1 and the observation's speed scale
    follow_distance: float = 8.0  # m, distance alpha_3-alpha_6 keep to their car (A.2's d)

    # --- controller of every vehicle (eqs. A.1-A.4; tram.control.SlidingModeParams) --------
    K: float = 0.5  # 1/s, A.1 gain (choice)
    c1: float = -0.4  # 1/s, A.3 (choice; c1 / c2 < 0)
    c2: float = 1.0  # A.2, A.3 (choice)
    mu: float = 5.0  # m/s^2, A.2 switching gain (choice)
    phi: float = 1.0  # m/s, boundary layer of sign(sigma), 0: sign itself (choice)
    a_max: float = 5.0  # m/s^2, |a| of every vehicle (Paper A §6.1), also the accel. scale

    # --- observation (eq. A.5, Paper A §6.3) -------------------------------------------------
    sight_range: float = 100.0  # m, p_max: position scale; farther cars are not there (choice)

    # --- reward (Paper A §6.2) and invalid actions (Paper B §5.2) ----------------------------
    r_collision: float = -2.0
    r_timeout: float = -0.1
    r_invalid: float = -1.0  # following a car that is not there ("penalty" mode)
    j_max: float = 10.0  # m/s^3, jerk scale of the per-step comfort term (choice)
    invalid_action: str = "penalty"  # "penalty" (Paper A) | "mask" (Paper B's Q-masking)

    def __post_init__(self) -> None:
        check_field_types(self)
        object.__setattr__(
            self, "intention_weights", tuple(float(w) for w in self.intention_weights)
        )
        _ = self.controller  # the gains' own checks (K, c1, c2, mu, phi, a_max)
        for name in ("dt_physics", "time_limit", "lane_width", "car_length", "car_width"):
            _positive(self, name)
        for name in ("sight_range", "v_max", "j_max", "follow_distance", "lane_distance"):
            _positive(self, name)
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps!r}")
        if self.crossings not in (1, 2):
            raise ValueError(f"crossings must be 1 (single) or 2 (double), got {self.crossings!r}")
        if self.d_cross < self.lane_width:
            raise ValueError(
                f"d_cross must be >= lane_width ({self.lane_width:g} m: the two crossing roads "
                f"would overlap), got {self.d_cross!r}"
            )
        if self.car_width > self.lane_width:
            raise ValueError("car_width must be <= lane_width (a car fits its lane)")
        if not 1 <= self.n_cars_min <= self.n_cars_max <= self.n_obs_cars:
            raise ValueError("need 1 <= n_cars_min <= n_cars_max <= n_obs_cars")
        if self.n_obs_cars > 15:
            raise ValueError("n_obs_cars must be <= 15 (counter-RNG slot coordinates)")
        for lo, hi in (
            ("car_p_min", "car_p_max"),
            ("car_v_min", "car_v_max"),
            ("ego_p_min", "ego_p_max"),
            ("ego_v_min", "ego_v_max"),
        ):
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"{lo} must be <= {hi}")
        for name in ("car_v_min", "ego_v_min"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.car_p_max - self.car_p_min < (self.n_cars_max - 1) * self.lane_distance:
            raise ValueError(
                "car_p_max - car_p_min too short for n_cars_max cars lane_distance apart"
            )
        if self.car_p_max > self.sight_range:
            raise ValueError("car_p_max must be <= sight_range (every car is seen at the start)")
        w = self.intention_weights
        if len(w) != N_INTENTIONS or min(w) < 0 or sum(w) <= 0:
            raise ValueError(
                "intention_weights must be 3 non-negative weights (take way, give way, "
                f"cautious) with a positive sum, got {list(w)}"
            )
        for name in ("p_second_road", "cautious_ratio"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.goal_distance < self.collision_half:
            raise ValueError(
                f"goal_distance must be >= (car_length + car_width) / 2 = "
                f"{self.collision_half:g} m (ego clear of the last crossing)"
            )
        if self.invalid_action not in INVALID_ACTION_MODES:
            raise ValueError(
                f"invalid_action must be one of {INVALID_ACTION_MODES}, got {self.invalid_action!r}"
            )

    # --- derived quantities -------------------------------------------------------------
    @property
    def controller(self) -> SlidingModeParams:
        """The gains of eqs. A.1-A.4 (every vehicle uses the same tuning, Paper A §8)."""
        return SlidingModeParams(
            K=self.K, c1=self.c1, c2=self.c2, mu=self.mu, phi=self.phi, a_max=self.a_max
        )

    @property
    def n_actions(self) -> int:
        """alpha_1 keep set speed, alpha_2 stop in front of the intersection, alpha_3.. keep
        distance to car 1..n_obs_cars (Paper A §6.1)."""
        return 2 + self.n_obs_cars

    @property
    def decision_period(self) -> float:
        """s, the time one action is held: substeps * dt_physics (the reward's delta tau)."""
        return self.substeps * self.dt_physics

    @property
    def limit_substeps(self) -> int:
        """Physics steps in tau_m."""
        return round(self.time_limit / self.dt_physics)

    @property
    def collision_half(self) -> float:
        """m, half-length of a crossing's conflict zone along either path: (L + W) / 2."""
        return 0.5 * (self.car_length + self.car_width)

    @property
    def start_distance(self) -> float:
        """m, delta: the start of the intersection before its crossing point, (w_lane + L) / 2."""
        return 0.5 * (self.lane_width + self.car_length)

    @property
    def goal_position(self) -> float:
        """Ego's position (to the first crossing point) at success."""
        return -((self.crossings - 1) * self.d_cross + self.goal_distance)

    # --- (de)serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["intention_weights"] = list(self.intention_weights)
        return d

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> STGParams:
        """Build from a mapping of overrides; unknown keys raise ValueError naming them."""
        d = dict(d or {})
        valid = cls.field_names()
        for key in d:
            if key not in valid:
                raise ValueError(f"unknown STGParams key {key!r}; valid keys: {', '.join(valid)}")
        return cls(**d)

    def replace(self, **changes: Any) -> STGParams:
        return self.from_dict({**self.to_dict(), **changes})


def _positive(prm: STGParams, name: str) -> None:
    if not getattr(prm, name) > 0:
        raise ValueError(f"{name} must be positive, got {getattr(prm, name)!r}")
