"""Parameters of Paper B's intersection: the STG simulator (tram/sim/stg) with ego driven by
the MPC planner of §4.1 or the sliding-mode controller of §4.2, and the reward of §5.4.

`PaperBParams` is an `STGParams` (so the STG simulator's parts take it as they are) with
Paper B's own fields and defaults:
  - time: the MPC is discretised at 30 Hz (§5.4), so the physics runs at dt_physics = 1/30 s
    for both controllers (the same simulator for SM and MPC); a decision every 6 physics
    steps (0.2 s, Paper A's decision period), tau_m = 25 s (§5.4);
  - Q-masking (§5.2): invalid_action = "mask";
  - the reward (§5.4): 1 on success, -1 on failure (a collision), 0.5 on timeout, and
    B.18's f(p_crash, p_comf) on every other decision (`reward.py`), weights alpha and
    beta = 1 - alpha;
  - the MPC (§4.1, §5.3-§5.4): tram.control.mpc.MPCParams derived from the simulator's
    geometry and limits (`mpc`), re-solved at every decision and every `replan_every`
    physics steps in between (0: at decisions only).
Choices are recorded in docs/assumptions.md, section "Paper B".
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from tram.control.mpc import MPCParams
from tram.sim.stg.params import STGParams

EGO_CONTROLLERS = ("sliding_mode", "mpc")


@dataclass(frozen=True)
class PaperBParams(STGParams):
    """`STGParams` with Paper B's time base, reward and ego controller (units in comments)."""

    # --- STG fields with Paper B defaults -------------------------------------------------
    dt_physics: float = 1.0 / 30.0  # s, the MPC's 30 Hz (§5.4), for both controllers
    substeps: int = 6  # physics steps per decision: 0.2 s, Paper A's decision period (choice)
    invalid_action: str = "mask"  # Q-masking (§5.2)
    r_collision: float = -1.0  # "-1 on failure" (§5.4)
    r_timeout: float = 0.5  # "0.5 on timeout" (§5.4)

    # --- Paper B ---------------------------------------------------------------------------
    ego_controller: str = "mpc"  # "mpc" (§4.1) or "sliding_mode" (§4.2, eqs. B.8 = A.1-A.4)
    r_success: float = 1.0  # "1 on success" (§5.4; Paper A's was 1 - tau / tau_m)
    #: alpha of B.18 (beta = 1 - alpha, "alpha + beta = 1"); the thesis gives no value (choice)
    alpha: float = 0.5
    #: physics steps (1/30 s) between re-solves of the plan while a decision is held; the plan
    #: is always solved at a decision (its action sets the constraints). 0: at decisions only
    #: (5 Hz re-planning, the 30 Hz plan applied open loop in between; choice)
    replan_every: int = 0
    horizon: int = 100  # N (§5.4)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.ego_controller not in EGO_CONTROLLERS:
            raise ValueError(
                f"ego_controller must be one of {EGO_CONTROLLERS}, got {self.ego_controller!r}"
            )
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1] (beta = 1 - alpha), got {self.alpha!r}")
        if self.replan_every < 0:
            raise ValueError(
                f"replan_every must be >= 0 (0: at decisions only), got {self.replan_every!r}"
            )
        if self.horizon < max(self.substeps, self.replan_every, 2):
            raise ValueError(
                "horizon must be >= 2 and cover a decision (substeps) and a re-plan period "
                f"(replan_every) of physics steps, got {self.horizon!r}"
            )
        _ = self.mpc  # MPCParams' own checks

    @property
    def beta(self) -> float:
        """B.18's comfort weight: alpha + beta = 1 (§5.4)."""
        return 1.0 - self.alpha

    @cached_property
    def mpc(self) -> MPCParams:
        """The planner's parameters: B.17's tuning and N (MPCParams' defaults) at the
        simulator's physics step, ego's |a| <= a_max (§5.3), the conflict zone and Delta
        (car_length + car_width) / 2 (where the simulator counts a collision), the
        simulator's follow distance and jerk scale (sigma of p_comf), braking at a_max as
        the fallback, and the swept zone test (the simulator's collision test is swept; built
        once per params)."""
        return MPCParams(
            dt=self.dt_physics,
            horizon=self.horizon,
            a_min=-self.a_max,
            a_max=self.a_max,
            zone=self.collision_half,
            delta=self.collision_half,
            follow_distance=self.follow_distance,
            comfort_jerk=self.j_max,
            fallback_decel=self.a_max,
            zone_test="swept",
        )
