"""Parameters of the Paper D intersection simulator.

Defaults come from Paper D, Table 2 ("Hyperparameters of Simulator") and sections 3.1, 4.1,
4.2 and 5.6. Values the thesis leaves open are marked "choice" and documented in
docs/assumptions.md, section "Simulation (Paper D)".

Geometry (one dimension per lane). Every vehicle's position is the distance from its *front
bumper* to the near edge of the conflict zone, positive before the intersection. The conflict
zone is the square where the two lanes cross, `lane_width` long along each lane. A vehicle of
length `car_length` occupies the zone while ``-(lane_width + car_length) < p < 0``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

# the generic type check of every params dataclass (Paper C's and the training tables' too)
from tram.validation import check_field_types


def physics_substeps(dt_decision: float, dt_physics: float) -> int:
    """Physics substeps per decision; dt_decision must be a positive integer multiple of dt_physics."""
    ratio = dt_decision / dt_physics if dt_physics > 0 else 0.0
    if dt_physics <= 0 or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError("dt_decision must be a positive integer multiple of dt_physics")
    return int(round(ratio))


#: yield_release: "ego_cleared": a yielder waits at its line until ego's rear has left the
#: conflict zone; "stand_time": also drives on after standing still yield_release_time s;
#: "ego_stopped_or_far": a standing yielder also drives on when ego stands still or is farther
#: than yield_release_distance from the zone; "never": yielders never drive on.
YIELD_RELEASES = ("ego_cleared", "stand_time", "ego_stopped_or_far", "never")
#: deadlock_rule, when ego has stood T_stop: "any_yielder": deadlock if some waiting (unreleased)
#: yielder stands still anywhere; "near_yielder": only a standing waiting yielder within
#: deadlock_distance of its line counts; "all_standing": every other car stands still and one
#: of them is a waiting yielder ("the other vehicles are at standstill and waiting", sec. 3.1).
DEADLOCK_RULES = ("any_yielder", "near_yielder", "all_standing")
#: respawn_gap: "safe" d0 + v0 T_gap, "d0" d0 only, "none" no overlap (gap >= 0).
RESPAWN_GAPS = ("safe", "d0", "none")
RESPAWN_QUEUES = ("first", "any")
RESPAWN_POSITIONS = ("p_lim", "uniform")

#: The rules of the simulator before issue 9 (scenario preset `paperD-easy`): values of the
#: parameters added by issue 9 that reproduce it. A resolved config omits these parameters
#: while they hold these values, so run keys made before issue 9 stay valid
#: (tram/sim/paper_d/kind.py).
LEGACY_RULES: dict[str, Any] = {
    "yield_release_time": 4.0,
    "yield_release_distance": 30.0,
    "deadlock_rule": "any_yielder",
    "deadlock_distance": 5.0,
    "respawn_gap": "safe",
    "respawn_queue": "first",
    "respawn_position": "p_lim",
    "intention_switch": 0.0,
    "accel_noise": 0.0,
}


#: The rules of issue 9's calibration rounds 1-4 (candidate `clr-all`, scenario preset
#: `paperD-clr-all`): a 3.5 m conflict zone, half the cars yield, and a passed car re-enters at
#: p_lim after U(0, 4) s with a safe gap. Round 5 replaced them (docs/results/paperD-calibration.md).
CLR_ALL_RULES: dict[str, Any] = {
    "p_yield": 0.5,
    "lane_width": 3.5,
    "respawn_delay_min": 0.0,
    "respawn_delay_max": 4.0,
    "respawn_gap": "safe",
    "respawn_queue": "first",
    "respawn_position": "p_lim",
}


@dataclass(frozen=True)
class IntersectionParams:
    """Frozen simulator parameters (thesis defaults; units in comments)."""

    # --- time ---------------------------------------------------------------------------
    dt_decision: float = 2.0  # s, decision time dt (Table 2)
    dt_physics: float = 0.25  # s, physics substep (choice: 8 substeps per decision)
    time_limit: float = 60.0  # s, episode truncation -> outcome "timeout" (choice)

    # --- crossing traffic (Table 2, section 4.1) ---------------------------------------
    n_cars: int = 4  # cars in the crossing lane = traffic density, 1..4 (sec. 5.1)
    n_obs_cars: int = 4  # N, max observed vehicles = car slots in the observation (Table 2)
    p_lim: float = 50.0  # m, maximum initial distance / respawn position (Table 2)
    p_spawn_min: float = 10.0  # m, nearest initial car position (choice)
    v0_min: float = 2.0  # m/s, initial speed range v_n^0 (Table 2)
    v0_max: float = 7.0  # m/s
    v_desired_min: float = 2.0  # m/s, desired speed range v_n^desired (Table 2)
    v_desired_max: float = 7.0  # m/s
    alpha_b_min: float = 0.5  # m/s^2, IDM comfortable deceleration range, per car (Table 2)
    alpha_b_max: float = 4.0  # m/s^2
    #: probability that a spawned car has intention "yield" (choice, calibrated: issue 9 round 5;
    #: one car in eight; 0.5 before)
    p_yield: float = 0.125
    #: s, delay before a passed car re-enters (choice; calibrated, issue 9 round 5: at once,
    #: so the lane keeps its n_cars, sec. 4.1; U(0, 4) s before)
    respawn_delay_min: float = 0.0
    respawn_delay_max: float = 0.0
    #: when a yielding car drives on (choice, sec. 3.1): see YIELD_RELEASES. Defaults from the
    #: calibration of issue 9 (docs/results/paperD-calibration.md); the rules before it are
    #: LEGACY_RULES (scenario preset `paperD-easy`)
    yield_release: str = "ego_cleared"
    yield_release_time: float = 4.0  # s, T of "stand_time": standstill before a yielder goes
    yield_release_distance: float = 30.0  # m, d of "ego_stopped_or_far"
    #: which standing cars make a stop a deadlock (choice, secs. 3.1, 4.2): see DEADLOCK_RULES
    deadlock_rule: str = "all_standing"
    deadlock_distance: float = 5.0  # m, "near_yielder": a yielder this close to its line counts
    #: bumper gap a respawned car needs to the car ahead (choice, sec. 4.1): see RESPAWN_GAPS
    respawn_gap: str = "d0"
    #: which ready slot may respawn in a substep: "first" ready slot only, or "any" (the first
    #: ready slot that has room); at most one car enters per substep either way (choice)
    respawn_queue: str = "any"
    #: where a respawned car enters: "p_lim" (the lane start) or "uniform" (a new p_n^0,
    #: uniform in [p_spawn_min, p_lim], where it has room) (choice, sec. 4.1)
    respawn_position: str = "uniform"
    overtake: bool = False  # sec. 5.6: the conflict car uses only the free-road term D.10
    #: probability per decision step that a car flips its intention (Table 2's xi = 5 % is the
    #: filter's; here the simulated cars, choice, default 0 = cars keep their intention). Only
    #: a car whose front is before its line may flip, and to "yield" only if it can still stop
    #: d0 before the line at b_max (dynamics.switch_intentions)
    intention_switch: float = 0.0
    #: m/s^2, std of a Gaussian added to every crossing car's acceleration, one draw per car and
    #: decision step held over its substeps as in the filter's prediction (Table 2's sigma_a,
    #: Alg. 4 l. 9; choice, default 0)
    accel_noise: float = 0.0

    # --- IDM (eqs. D.7-D.10, Table 2) ----------------------------------------------------
    a_max: float = 0.73  # m/s^2, IDM maximum acceleration (Table 2)
    delta: float = 4.0  # IDM acceleration exponent (Table 2)
    d0: float = 2.0  # m, IDM minimum distance (Table 2)
    T_gap: float = 1.5  # s, IDM desired time gap (Table 2)
    car_length: float = 4.0  # m, vehicle length l_n (Table 2), ego included
    b_max: float = 9.0  # m/s^2, physical braking limit on every IDM deceleration (choice)
    gap_eps: float = 0.1  # m, smallest distance used in the D.9 denominator (choice)

    # --- ego vehicle (Table 2, sections 3.1, 4.1) ---------------------------------------
    ego_v0: float = 5.0  # m/s, ego initial speed (Table 2)
    ego_v_desired: float = 5.0  # m/s, ego desired speed (Table 2)
    ego_alpha_b: float = 2.0  # m/s^2, ego IDM deceleration parameter (choice)
    ego_start_min: float = 10.0  # m, clip of the conflict-spawned start distance (choice)
    ego_start_max: float = 80.0  # m
    lane_width: float = 3.5  # m, conflict-zone length along each lane (choice)
    goal_distance: float = 10.0  # m, goal past the far edge of the conflict zone (choice)

    # --- stopping (sections 3.1, 4.2) ---------------------------------------------------
    T_stop: float = 10.0  # s, stop time limit (Table 2)
    v_stop: float = 0.1  # m/s, speed below which a vehicle counts as standing still (choice)

    # --- observation noise (eqs. D.13, D.14, Table 2) -------------------------------------
    sigma_p: float = 2.0  # m, position noise
    sigma_v: float = 1.0  # m/s, velocity noise

    # --- rewards (section 4.2) ----------------------------------------------------------
    r_goal: float = 8.0
    r_collision: float = -10.0
    r_safe_stop: float = 0.4
    r_deadlock: float = -0.6
    r_step: float = -0.01  # every non-terminal decision step (and the truncating one)

    def __post_init__(self) -> None:
        check_field_types(self)
        physics_substeps(self.dt_decision, self.dt_physics)
        if not 1 <= self.n_cars <= self.n_obs_cars:
            raise ValueError("need 1 <= n_cars <= n_obs_cars")
        if self.n_cars > 15:
            raise ValueError("n_cars must be <= 15 (car ids reserve 4 bits for the slot)")
        for lo, hi in [
            ("v0_min", "v0_max"),
            ("v_desired_min", "v_desired_max"),
            ("alpha_b_min", "alpha_b_max"),
            ("respawn_delay_min", "respawn_delay_max"),
            ("ego_start_min", "ego_start_max"),
            ("p_spawn_min", "p_lim"),
        ]:
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"{lo} must be <= {hi}")
        if self.v_desired_min <= 0 or self.ego_v_desired <= 0:
            raise ValueError("desired speeds must be positive")
        span = self.p_lim - self.p_spawn_min
        if span < (self.n_cars - 1) * (self.car_length + self.d0):
            raise ValueError("p_lim - p_spawn_min too short for n_cars with gap car_length + d0")
        for name, valid in (
            ("yield_release", YIELD_RELEASES),
            ("deadlock_rule", DEADLOCK_RULES),
            ("respawn_gap", RESPAWN_GAPS),
            ("respawn_queue", RESPAWN_QUEUES),
            ("respawn_position", RESPAWN_POSITIONS),
        ):
            if getattr(self, name) not in valid:
                raise ValueError(
                    f"{name} must be one of {', '.join(valid)}, got {getattr(self, name)!r}"
                )
        for name in ("yield_release_time", "yield_release_distance", "deadlock_distance"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.b_max <= 0:
            raise ValueError("b_max must be positive (a very large value disables the floor)")
        if not 0.0 <= self.p_yield <= 1.0:
            raise ValueError("p_yield must be in [0, 1]")
        if not 0.0 <= self.intention_switch <= 1.0:
            raise ValueError("intention_switch must be in [0, 1]")
        if self.accel_noise < 0:
            raise ValueError("accel_noise must be >= 0")

    # --- derived quantities -------------------------------------------------------------
    @property
    def n_substeps(self) -> int:
        """Physics substeps per decision step."""
        return physics_substeps(self.dt_decision, self.dt_physics)

    @property
    def zone_exit(self) -> float:
        """Position (m) at which a vehicle's rear leaves the conflict zone: -(W + L)."""
        return -(self.lane_width + self.car_length)

    @property
    def release_substeps(self) -> int:
        """Consecutive standstill substeps after which "stand_time" releases a yielder."""
        return round(self.yield_release_time / self.dt_physics)

    @property
    def respawn_gap_terms(self) -> tuple[float, float]:
        """(constant m, time gap s) of the bumper gap a respawned car needs: c + v0 * t."""
        terms = {"safe": (self.d0, self.T_gap), "d0": (self.d0, 0.0), "none": (0.0, 0.0)}
        return terms[self.respawn_gap]

    @property
    def stop_substeps(self) -> int:
        """Consecutive standstill substeps that make T_stop."""
        return int(round(self.T_stop / self.dt_physics))

    @property
    def limit_substeps(self) -> int:
        """Substeps in the time limit (rounded up to whole decisions)."""
        n = self.n_substeps
        return int(-(-round(self.time_limit / self.dt_physics) // n) * n)

    # --- (de)serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> IntersectionParams:
        """Build from a mapping of overrides; unknown keys raise ValueError.

        A mapping that spells out every parameter older than issue 9 is a resolved config
        (`compact_dict`): the parameters it omits hold their LEGACY_RULES value."""
        d = dict(d or {})
        valid = cls.field_names()
        for key in d:
            if key not in valid:
                raise ValueError(
                    f"unknown IntersectionParams key {key!r}; valid keys: {', '.join(valid)}"
                )
        if set(valid) - set(LEGACY_RULES) <= set(d):
            d = {**LEGACY_RULES, **d}
        return cls(**d)

    def compact_dict(self) -> dict[str, Any]:
        """to_dict() less the parameters added by issue 9 that hold their LEGACY_RULES value:
        the resolved config of a scenario, so that a config of the rules before issue 9
        (preset `paperD-easy`) keeps the run keys it had."""
        return {
            k: v for k, v in self.to_dict().items() if k not in LEGACY_RULES or v != LEGACY_RULES[k]
        }

    def replace(self, **changes: Any) -> IntersectionParams:
        return self.from_dict({**self.to_dict(), **changes})
