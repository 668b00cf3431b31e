"""The cvxpy reference (problem B.5 with Parameters, Clarabel): DPP, compiled once, statuses
instead of exceptions."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from cvxpy.reductions.solvers.solving_chain import SolvingChain

from tram.control.mpc import FAILED, INFEASIBLE, OPTIMAL, MPCParams, MPCProblem, solve_reference
from tram.control.mpc.solution import fallback_plan

PRM = MPCParams()
N = PRM.horizon
NONE_LO, NONE_HI = np.full(N, -np.inf), np.full(N, np.inf)


def test_problem_is_dpp():
    assert MPCProblem(PRM).problem.is_dcp(dpp=True)


def test_resolving_with_new_parameters_does_not_recompile(monkeypatch):
    calls = []
    apply = SolvingChain.apply

    def counted(self, *args, **kwargs):
        calls.append(1)
        return apply(self, *args, **kwargs)

    monkeypatch.setattr(SolvingChain, "apply", counted)
    prob = MPCProblem(PRM)
    prob.solve_one([0.0, 12.0, 0.0], 20.0, NONE_LO, np.full(N, 30.0))
    cache = (prob.problem._cache.param_prog, prob.problem._cache.solving_chain)
    assert cache[0] is not None and len(calls) == 1
    values = []
    for v0, hi in ((15.0, 40.0), (8.0, 25.0), (20.0, 60.0)):
        st, x, _, _ = prob.solve_one([0.0, v0, 0.0], 20.0, NONE_LO, np.full(N, hi))
        assert st == OPTIMAL and x[0, -1] <= hi + 1e-6
        values.append(x[0, -1])
    assert len(calls) == 1  # the full compilation ran once, on the first solve
    assert prob.problem._cache.param_prog is cache[0]
    assert prob.problem._cache.solving_chain is cache[1]
    assert len(set(np.round(values, 6))) == 3  # the new values were used


def test_reference_speed_without_bounds_is_kept_at_zero_cost():
    st, x, u, cost = MPCProblem(PRM).solve_one([0.0, 20.0, 0.0], 20.0, NONE_LO, NONE_HI)
    assert st == OPTIMAL
    np.testing.assert_allclose(x[1], 20.0, atol=1e-6)
    np.testing.assert_allclose(u, 0.0, atol=1e-5)
    assert abs(cost) < 1e-6


def test_infeasible_is_a_status_with_the_fallback_plan():
    # 20 m/s must stop within 20 m: braking at 5 m/s^2 needs 40 m
    x0 = np.array([[0.0, 20.0, 0.0], [0.0, 5.0, 0.0]])
    hi = np.full((2, N), 20.0)
    plan = solve_reference(x0, 20.0, np.full((2, N), -np.inf), hi, PRM)
    assert plan.status.tolist() == [INFEASIBLE, OPTIMAL]
    fb = fallback_plan(x0[:1], PRM)
    np.testing.assert_array_equal(plan.j[0], fb[3][0])
    assert np.isnan(plan.cost[0]) and plan.p_crash.tolist() == [1.0, 0.0]
    assert plan.p[1].max() <= 20.0 + 1e-6


def test_solver_errors_are_failed_not_raised(monkeypatch):
    def broken(*args, **kwargs):
        raise cp.error.SolverError("Solver 'CLARABEL' failed")

    prob = MPCProblem(PRM)
    monkeypatch.setattr(prob.problem, "solve", broken)
    plan = solve_reference(
        np.array([[0.0, 10.0, 0.0]]), 20.0, NONE_LO[None], NONE_HI[None], PRM, prob
    )
    assert plan.status.tolist() == [FAILED]
    np.testing.assert_array_equal(plan.a, fallback_plan(np.array([[0.0, 10.0, 0.0]]), PRM)[2])


def test_no_bound_reaches_clarabel_as_infinite():
    """A "none" bound (+-inf, or |b| >= BIG) is Clarabel's infinity in the compiled data, so
    its presolve drops the row; real bounds pass unchanged."""
    from tram.control.mpc.params import BIG
    from tram.control.mpc.problem import CLARABEL_INF

    prob = MPCProblem(PRM)
    prob.set([0.0, 12.0, 0.0], 20.0, NONE_LO, np.full(N, 30.0))
    b = prob.problem.get_problem_data(cp.CLARABEL)[0]["b"]
    none_limits = sum(abs(v) >= BIG for v in PRM.limits().values())
    assert none_limits >= 1  # v_max and the jerk limits are "none" by default
    assert np.sum(np.abs(b) >= CLARABEL_INF) == N * (1 + none_limits)  # p_lo and those
    assert np.sum(np.isclose(b, 30.0)) == N  # p_hi as given
