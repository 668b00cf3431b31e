"""Parameters of the Paper D joint particle filter (section 3.2, Algorithms 3-4, Table 2).

The filter is the ego vehicle's *model* of the crossing traffic. Its physical constants default
to the simulator's (Table 2) and `FilterParams.from_env` copies them from an
`IntersectionParams`, so a scenario that changes the IDM or the time step changes the filter's
prediction model with it. Values the thesis leaves open are marked "choice" and documented in
docs/assumptions.md, section "Belief (Paper D particle filter)".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tram.sim.paper_d.params import physics_substeps

CAR_PARAMS = ("sampled", "nominal")
YIELD_RELEASE = ("ego_cleared", "never")
#: The simulator's release rules that the prediction cannot follow (a particle has no
#: standstill timer, and ego's future is unknown): the filter predicts "ego_cleared" for them
#: and leaves an earlier release to the intention switch xi (Table 2; docs/assumptions.md).
ENV_RELEASE = {"stand_time": "ego_cleared", "ego_stopped_or_far": "ego_cleared"}
BACKENDS = ("auto", "numpy", "numba")

#: IntersectionParams fields the filter copies in `from_env` under another name: a new car's
#: particles start with the traffic's share of yielders (Alg. 3's 50/50 for an even mix).
ENV_RENAMED = {"p_yield": "prior_yield"}
#: IntersectionParams fields the filter copies in `from_env` (same name in both dataclasses).
ENV_FIELDS = (
    "dt_decision",
    "dt_physics",
    "sigma_p",
    "sigma_v",
    "a_max",
    "delta",
    "d0",
    "T_gap",
    "car_length",
    "b_max",
    "gap_eps",
    "lane_width",
    "v_desired_min",
    "v_desired_max",
    "alpha_b_min",
    "alpha_b_max",
    "yield_release",
)


@dataclass(frozen=True)
class FilterParams:
    """Frozen particle-filter parameters (Table 2 defaults; units in comments)."""

    # --- particle filter (Table 2, section 3.2) -----------------------------------------
    n_particles: int = 100  # M, number of joint particles (Table 2)
    resample_threshold: float = (
        75.0  # M_threshold: resample when ESS < this (Table 2, Alg. 4 l. 19)
    )
    sigma_a: float = (
        0.1  # m/s^2, std of the acceleration noise N(0, sigma_a^2) (Table 2, Alg. 4 l. 9)
    )
    xi: float = 0.05  # intention switch probability per decision step (Table 2, Alg. 4 l. 7)
    #: share of a new car's particles that yield (Alg. 3: 50 %; `from_env` copies the
    #: scenario's p_yield, the traffic's base rate, so the prior is the model's own; choice)
    prior_yield: float = 0.5
    carry_weights: bool = (
        True  # w <- w * likelihood between resamplings (choice; Alg. 4 l. 14 literal: False)
    )
    resample_on_new_car: bool = (
        True  # resample before a new car joins so Alg. 3's w = 1/M holds (choice)
    )
    car_params: str = (
        "sampled"  # per-particle v_desired, alpha_b: "sampled" from Table 2 ranges | "nominal"
    )
    yield_release: str = (
        "ego_cleared"  # yield particles drive on once ego cleared the zone (sim default)
    )
    backend: str = "auto"  # "numba" kernel when importable, else "numpy"

    # --- sensor model (eqs. D.13-D.14, Table 2) -------------------------------------------
    sigma_p: float = 2.0  # m, position noise of the Gaussian likelihood
    sigma_v: float = 1.0  # m/s, velocity noise

    # --- prediction model: IDM (eqs. D.7-D.10, Table 2; same constants as the simulator) --
    dt_decision: float = 2.0  # s, decision time dt (Table 2)
    dt_physics: float = 0.25  # s, prediction substep (the simulator's physics substep)
    a_max: float = 0.73  # m/s^2, IDM maximum acceleration
    delta: float = 4.0  # IDM acceleration exponent
    d0: float = 2.0  # m, IDM minimum distance
    T_gap: float = 1.5  # s, IDM desired time gap
    car_length: float = 4.0  # m, vehicle length
    b_max: float = 9.0  # m/s^2, braking limit on every IDM deceleration (simulator choice)
    gap_eps: float = 0.1  # m, smallest distance in the D.9 denominator (simulator choice)
    lane_width: float = 3.5  # m, conflict-zone length (ego has cleared at p_int <= -(W + L))
    v_desired_min: float = 2.0  # m/s, prior range of a car's desired speed (Table 2)
    v_desired_max: float = 7.0  # m/s
    alpha_b_min: float = 0.5  # m/s^2, prior range of a car's IDM alpha_b (Table 2)
    alpha_b_max: float = 4.0  # m/s^2

    def __post_init__(self) -> None:
        if self.n_particles < 2:
            raise ValueError("n_particles must be >= 2")
        if not 0.0 <= self.resample_threshold <= self.n_particles:
            raise ValueError("resample_threshold must be in [0, n_particles]")
        if not 0.0 <= self.xi <= 1.0:
            raise ValueError("xi must be in [0, 1]")
        if not 0.0 <= self.prior_yield <= 1.0:
            raise ValueError("prior_yield must be in [0, 1]")
        if self.sigma_a < 0 or self.sigma_p <= 0 or self.sigma_v <= 0:
            raise ValueError("sigma_a must be >= 0 and sigma_p, sigma_v > 0")
        physics_substeps(self.dt_decision, self.dt_physics)
        if self.car_params not in CAR_PARAMS:
            raise ValueError(f"car_params must be one of {CAR_PARAMS}, got {self.car_params!r}")
        if self.yield_release not in YIELD_RELEASE:
            raise ValueError(
                f"yield_release must be one of {YIELD_RELEASE}, got {self.yield_release!r}"
            )
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.v_desired_min <= 0 or self.v_desired_min > self.v_desired_max:
            raise ValueError("need 0 < v_desired_min <= v_desired_max")
        if self.alpha_b_min <= 0 or self.alpha_b_min > self.alpha_b_max:
            raise ValueError("need 0 < alpha_b_min <= alpha_b_max")

    # --- derived ------------------------------------------------------------------------
    @property
    def n_substeps(self) -> int:
        return physics_substeps(self.dt_decision, self.dt_physics)

    @property
    def zone_exit(self) -> float:
        """Position at which a vehicle's rear leaves the conflict zone, -(W + L)."""
        return -(self.lane_width + self.car_length)

    @property
    def v_desired_nominal(self) -> float:
        """Desired speed of every particle when car_params = "nominal" (middle of the range)."""
        return 0.5 * (self.v_desired_min + self.v_desired_max)

    @property
    def alpha_b_nominal(self) -> float:
        return 0.5 * (self.alpha_b_min + self.alpha_b_max)

    # --- (de)serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None) -> FilterParams:
        """Build from a mapping of overrides; unknown keys raise ValueError naming the key."""
        d = dict(d or {})
        valid = cls.field_names()
        for key in d:
            if key not in valid:
                raise ValueError(
                    f"unknown FilterParams key {key!r}; valid keys: {', '.join(valid)}"
                )
        return cls(**d)

    @classmethod
    def from_env(cls, env_params: Any = None, **overrides: Any) -> FilterParams:
        """Filter parameters whose physical constants are the scenario's (`IntersectionParams`
        or a dict), with `overrides` on top."""
        base: dict[str, Any] = {}
        if env_params is not None:
            get = (
                env_params.get
                if isinstance(env_params, Mapping)
                else lambda k, d=None: getattr(env_params, k, d)
            )
            for name in ENV_FIELDS:
                value = get(name, None)
                if value is not None:
                    base[name] = ENV_RELEASE.get(value, value) if name == "yield_release" else value
            for name, ours in ENV_RENAMED.items():
                value = get(name, None)
                if value is not None:
                    base[ours] = value
        return cls.from_dict({**base, **overrides})

    @property
    def n_take_way(self) -> int:
        """Particles of a new car that take way: M - round(M prior_yield), halves rounded
        toward yield, so 0.5 gives Alg. 3's M // 2 for every M."""
        return self.n_particles - int(self.n_particles * self.prior_yield + 0.5)

    def replace(self, **changes: Any) -> FilterParams:
        return self.from_dict({**self.to_dict(), **changes})
