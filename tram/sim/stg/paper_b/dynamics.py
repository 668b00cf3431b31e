"""One decision step of Paper B's intersection, vectorised over the batch (numpy).

The cars are the STG simulator's (tram.sim.stg.dynamics: their sliding-mode controllers and
intentions, Paper B §4.3); ego is driven by
  - "sliding_mode" (§4.2, B.8): the STG simulator's ego controller for the chosen short-term
    goal, its acceleration held over each physics step (eq. D.7's integration);
  - "mpc" (§4.1): the plan of problem B.5 for the chosen action, one `solve_batched` call
    over the whole batch at the start of the decision (and every `replan_every` physics steps
    while it is held); ego moves along the plan's states at its 1/30 s grid, which is the
    physics step (the plan is exact for its piecewise-constant jerk, B.5c). An infeasible
    plan (or a failed solve) sets p_crash = 1 and ego follows the fallback plan, maximum
    comfortable braking (tram.control.mpc.fallback_plan); each is counted per episode.
    A solver exception never leaves this module: every instance of that call is FAILED.
Collisions, goal and timeout are the STG simulator's; the reward is §5.4's (reward.py).
"""

from __future__ import annotations

import numpy as np

from tram.control import SlidingModeParams
from tram.control.mpc import (
    FAILED,
    INFEASIBLE,
    MPCParams,
    MPCPlan,
    build_bounds,
    fallback_plan,
    solve_batched,
    stg_action_kinds,
)
from tram.sim.kinematics import integrate
from tram.sim.stg.dynamics import (
    Traffic,
    car_accelerations,
    decode_actions,
    ego_acceleration,
    ego_to_crossing,
    step_outcome,
    stop_line,
    traffic,
    visible_cars,
)
from tram.sim.stg.outcomes import STGOutcome

from .params import PaperBParams
from .reward import b18, decision_reward, realised_comfort
from .state import PaperBState


def mpc_problem(s: PaperBState, action: np.ndarray, visible: np.ndarray, prm: PaperBParams):
    """Problem B.5's data for the chosen actions: x0 (E, 3) = (0, v, a) in the plan's frame
    (travelled distance from now; a = max(a, 0) at rest, docs/assumptions.md), and the
    bounds (lo, hi) (E, N) of tram.control.mpc.build_bounds: the STG action as take way /
    give way / follow car j (stg_action_kinds), ego's distances to go to each car's crossing
    point, the cars' positions and speeds (constant-velocity prediction), the cars ego sees,
    and alpha_2's stop line where stop is built as a stop (nan where there is none)."""
    mpc = prm.mpc
    kind, target = stg_action_kinds(action, mpc)
    line, has_line = stop_line(s.ego_p, prm)
    bound_line = np.where(has_line, line - prm.start_distance, np.nan)
    lo, hi = build_bounds(
        kind, target, ego_to_crossing(s.ego_p, s.lane, prm), s.p, s.v, visible, mpc, bound_line
    )
    a0 = np.where(s.ego_v <= 0.0, np.maximum(s.ego_a, 0.0), s.ego_a)
    x0 = np.stack([np.zeros_like(s.ego_v), s.ego_v, a0], axis=1)
    return x0, lo, hi


def safe_solve(x0, v_ref, lo, hi, mpc: MPCParams, solve=solve_batched) -> MPCPlan:
    """`solve` (solve_batched) that never raises: on an exception every instance of the call is
    FAILED and gets the fallback plan ("a solver failure never kills a run")."""
    try:
        return solve(x0, v_ref, lo, hi, mpc)
    except Exception:  # noqa: BLE001 - any solver fault becomes a status, by design
        E = x0.shape[0]
        p, v, a, j = fallback_plan(x0, mpc)
        nan = np.full(E, np.nan)
        status = np.full(E, FAILED, dtype=np.int8)
        return MPCPlan(status, p, v, a, j, nan, nan.copy(), np.zeros(E, dtype=np.int64))


def replan(
    s: PaperBState, rows: np.ndarray, action: np.ndarray, visible: np.ndarray, prm, solve
) -> tuple[PaperBState, MPCPlan]:
    """Solve B.5 for the environments `rows` (one batched call) and make their plans ego's:
    plan states from k = 0, statuses counted per episode."""
    sub = s.take(rows)
    x0, lo, hi = mpc_problem(sub, action[rows], visible[rows], prm)
    plan = safe_solve(x0, prm.v_max, lo, hi, prm.mpc, solve)
    pp, pv, pa, pk = s.plan_p.copy(), s.plan_v.copy(), s.plan_a.copy(), s.plan_k.copy()
    pp[rows], pv[rows], pa[rows], pk[rows] = plan.p, plan.v, plan.a, 0
    infeasible, failed = s.infeasible_plans.copy(), s.failed_plans.copy()
    infeasible[rows] += plan.status == INFEASIBLE
    failed[rows] += plan.status == FAILED
    s = s.replace(
        plan_p=pp, plan_v=pv, plan_a=pa, plan_k=pk, infeasible_plans=infeasible, failed_plans=failed
    )
    return s, plan


def ego_from_plan(s: PaperBState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ego's (distance to go, speed, acceleration) one plan step on: the plan's next state
    (speeds floored at 0, as the simulator's)."""
    rows = np.arange(s.plan_k.shape[0])
    k = s.plan_k
    travelled = s.plan_p[rows, k + 1] - s.plan_p[rows, k]
    return (
        s.ego_p - np.maximum(travelled, 0.0),
        np.maximum(s.plan_v[rows, k + 1], 0.0),
        s.plan_a[rows, k + 1],
    )


def physics_step(
    s: PaperBState,
    act: np.ndarray,
    follow: np.ndarray,
    car: np.ndarray,
    target_offset: np.ndarray,
    tr: Traffic,
    active: np.ndarray,
    prm: PaperBParams,
    ctl: SlidingModeParams,
) -> tuple[PaperBState, np.ndarray]:
    """One physics step of the `active` environments (the STG simulator's, with ego moved by
    its controller). Returns (new state, outcome (E,) int8: SUCCESS, COLLISION or NONE)."""
    a_c = car_accelerations(s, tr, prm, ctl)
    dt = np.where(active, prm.dt_physics, 0.0)
    if prm.ego_controller == "mpc":
        ego_p1, ego_v1, a_e = ego_from_plan(s)
        ego_p1 = np.where(active, ego_p1, s.ego_p)
        ego_v1 = np.where(active, ego_v1, s.ego_v)
    else:
        a_e = ego_acceleration(s, act, follow, car, target_offset, prm, ctl)
        ego_p1, ego_v1 = integrate(s.ego_p, s.ego_v, a_e, dt)
    p1, v1 = integrate(s.p, s.v, a_c, dt[:, None])
    out = step_outcome(s, ego_p1, p1, active, tr, prm)
    n = s.replace(
        ego_p=ego_p1,
        ego_v=ego_v1,
        ego_a=np.where(active, a_e, s.ego_a),
        substep=s.substep + active,
        p=p1,
        v=v1,
        a=np.where(active[:, None], a_c, s.a),
        plan_k=s.plan_k + active,
    )
    return n, out


def decision_step(
    s: PaperBState,
    action: np.ndarray,
    visible: np.ndarray,
    prm: PaperBParams,
    ctl: SlidingModeParams,
    solve=solve_batched,
) -> tuple[PaperBState, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """One decision: `action` (E,) held for `substeps` physics steps, ego under its controller.

    Invalid actions (a car that is not there, §5.2's Q-masking makes them rare): the STG
    simulator's keep set speed for the sliding-mode ego; for the MPC ego, build_bounds builds
    what keep set speed builds. No penalty unless invalid_action = "penalty".
    Returns (state, outcome (E,) int8, reward (E,), terms): terms holds the decision's
    p_crash (1 where any plan solved during it was not OPTIMAL; 0 for the sliding-mode ego,
    which has no plan) and p_comf (§5.4: of the plan solved at the decision for the MPC ego;
    of the accelerations and jerks applied over the decision for the sliding-mode ego)."""
    E = s.p.shape[0]
    rows = np.arange(E)
    car, invalid, follow, act, target_offset = decode_actions(s, action, visible, prm)
    tr = traffic(s, prm)
    mpc_ego = prm.ego_controller == "mpc"
    t_start = s.substep * prm.dt_physics
    p_crash = np.zeros(E)
    if mpc_ego:
        s, plan = replan(s, rows, action, visible, prm, solve)
        p_crash = plan.p_crash
        p_comfort = plan.p_comf(prm.mpc)
    a_path = np.empty((E, prm.substeps + 1))
    a_path[:, 0] = s.ego_a
    outcome = np.zeros(E, dtype=np.int8)
    active = np.ones(E, dtype=bool)
    for i in range(prm.substeps):
        if mpc_ego and i > 0 and prm.replan_every and i % prm.replan_every == 0:
            idx = np.flatnonzero(active)
            s, again = replan(s, idx, action, visible_cars(s, prm), prm, solve)
            p_crash[idx] = np.maximum(p_crash[idx], again.p_crash)
        s, out = physics_step(s, act, follow, car, target_offset, tr, active, prm, ctl)
        a_path[:, i + 1] = s.ego_a
        outcome = np.where(active, out, outcome)
        active = active & (out == 0)
        if not active.any():
            break
    a_path[:, i + 2 :] = a_path[:, i + 1 : i + 2]  # frozen after a terminal event
    if not mpc_ego:
        p_comfort = realised_comfort(a_path, prm.dt_physics, prm.mpc)
    timeout = (outcome == 0) & (s.substep >= prm.limit_substeps)
    outcome = np.where(timeout, np.int8(STGOutcome.TIMEOUT), outcome).astype(np.int8)
    t_pred = np.where(np.isnan(s.t_pred) & (p_crash > 0), t_start, s.t_pred)
    tau = s.substep * prm.dt_physics
    f = b18(p_crash, p_comfort, tau, t_pred, prm.decision_period, prm.alpha)
    reward = decision_reward(
        outcome == STGOutcome.SUCCESS,
        outcome == STGOutcome.COLLISION,
        outcome == STGOutcome.TIMEOUT,
        f,
        prm.r_success,
        prm.r_collision,
        prm.r_timeout,
    )
    if prm.invalid_action == "penalty":
        reward = reward + np.where(invalid, prm.r_invalid, 0.0)
    s = s.replace(
        steps=s.steps + 1,
        ep_return=s.ep_return + reward,
        invalid_actions=s.invalid_actions + invalid,
        t_pred=t_pred,
    )
    return s, outcome, reward, {"p_crash": p_crash, "p_comf": p_comfort}
