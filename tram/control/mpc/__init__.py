"""Paper B's MPC planner (§4.1, eqs. B.3-B.7; tuning §5.3-§5.4) as array functions.

    kind, target = stg_action_kinds(action, prm)                     # STG action -> kind
    lo, hi = build_bounds(kind, target, ego_cross, car_p, car_v, present, prm, stop_line)
    plan = solve_batched(x0, v_ref, lo, hi, prm)                     # E instances at once
    plan.status, plan.j[:, 0], plan.p_crash, plan.p_comf(prm)        # B.18's two terms

`solve_reference` solves the same instances with Clarabel through the compiled cvxpy problem
(`MPCProblem`), one at a time: the reference the batched solver is tested against.
Modules: params (MPCParams, the model), bounds (B.5d per action), problem (cvxpy + Clarabel),
kernel + batched (the batched interior-point solver), solution (plans, statuses, fallback,
p_comf).
"""

from .batched import solve_batched
from .bounds import (
    FOLLOW,
    FREE,
    GIVE_WAY,
    KIND_NAMES,
    STOP,
    TAKE_WAY,
    build_bounds,
    give_way_bounds,
    predicted,
    stg_action_kinds,
    take_way_bounds,
)
from .params import BIG, MPCParams
from .problem import MPCProblem, solve_reference
from .solution import (
    FAILED,
    INFEASIBLE,
    OPTIMAL,
    STATUS_NAMES,
    MPCPlan,
    comfort_sigma,
    fallback_plan,
    p_comf,
    plan_cost,
    rollout,
)

__all__ = [
    "BIG",
    "FAILED",
    "FOLLOW",
    "FREE",
    "GIVE_WAY",
    "INFEASIBLE",
    "KIND_NAMES",
    "OPTIMAL",
    "STATUS_NAMES",
    "STOP",
    "TAKE_WAY",
    "MPCParams",
    "MPCPlan",
    "MPCProblem",
    "build_bounds",
    "comfort_sigma",
    "fallback_plan",
    "give_way_bounds",
    "p_comf",
    "plan_cost",
    "predicted",
    "rollout",
    "solve_batched",
    "solve_reference",
    "stg_action_kinds",
    "take_way_bounds",
]
