"""The batched solver against Clarabel on random STG scenes, feasible and infeasible.

Tolerance (stated): where both are OPTIMAL, |p| <= 1e-4 m, |v| <= 1e-4 m/s, |a| <= 1e-4
m/s^2 and |j| <= 2e-3 m/s^3 at every step, and the cost to a relative 1e-7, against Clarabel
at tight tolerances (1e-11); the status (OPTIMAL / INFEASIBLE / FAILED) must be the same on
every instance, with the sound bound check before the kernel (the default) and without it
(the kernel's own classification by its slack). (Clarabel at its default 1e-8 is itself only within ~2e-4 m / 6e-3 m/s^3 of
its tight solution, so the comparison uses the tight one.)
"""

from __future__ import annotations

import numpy as np
import pytest
from mpc_instances import random_instances

from tram.control.mpc import (
    FAILED,
    INFEASIBLE,
    OPTIMAL,
    MPCParams,
    fallback_plan,
    solve_batched,
    solve_reference,
)
from tram.control.mpc.batched import reach, surely_infeasible

PRM = MPCParams()
TIGHT = dict(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, tol_ktratio=1e-9)
TOL = {"p": 1e-4, "v": 1e-4, "a": 1e-4, "j": 2e-3}


@pytest.fixture(scope="module")
def solved():
    x0, v_ref, lo, hi, kind = random_instances(300, seed=7, prm=PRM)
    return (
        (x0, v_ref, lo, hi, kind),
        solve_batched(x0, v_ref, lo, hi, PRM),
        solve_reference(x0, v_ref, lo, hi, PRM, **TIGHT),
        solve_batched(x0, v_ref, lo, hi, PRM, precheck=False),
    )


def test_statuses_match_clarabel(solved):
    (_, _, _, _, kind), bat, ref, kernel_only = solved
    assert ref.status.tolist() == bat.status.tolist()
    assert ref.status.tolist() == kernel_only.status.tolist()
    assert (ref.status == OPTIMAL).sum() >= 60 and (ref.status == INFEASIBLE).sum() >= 60
    assert (ref.status == FAILED).sum() == 0
    # both routes to INFEASIBLE are exercised: the bound check, and the kernel's slack
    assert ((bat.status == INFEASIBLE) & (bat.iterations == 0)).sum() >= 20
    assert np.all(kernel_only.iterations > 0)
    assert len(np.unique(kind[ref.status == OPTIMAL])) >= 3  # several kinds feasible


def test_plans_match_clarabel_within_tolerance(solved):
    _, bat, ref, kernel_only = solved
    ok = ref.status == OPTIMAL
    for name, tol in TOL.items():
        diff = np.abs(getattr(bat, name)[ok] - getattr(ref, name)[ok]).max()
        assert diff <= tol, (name, diff)
        np.testing.assert_array_equal(getattr(kernel_only, name), getattr(bat, name))
    np.testing.assert_allclose(bat.cost[ok], ref.cost[ok], rtol=1e-7)
    assert np.all(bat.violation[ok] <= PRM.violation_tol)


def test_plans_respect_the_bounds_and_limits(solved):
    (_, _, lo, hi, _), bat, _, _ = solved
    ok = bat.status == OPTIMAL
    assert np.all(bat.p[ok, 1:] >= lo[ok] - 1e-6) and np.all(bat.p[ok, 1:] <= hi[ok] + 1e-6)
    assert np.all(bat.v[ok, 1:] >= -1e-6)
    assert np.all(np.abs(bat.a[ok, 1:]) <= 5.0 + 1e-6)


def test_infeasible_and_failed_get_the_fallback(solved):
    (x0, _, _, _, _), bat, _, _ = solved
    bad = bat.status != OPTIMAL
    fb = fallback_plan(x0[bad], PRM)
    np.testing.assert_array_equal(bat.j[bad], fb[3])
    assert np.all(np.isnan(bat.cost[bad])) and np.all(bat.p_crash[bad] == 1.0)


def test_surely_infeasible_is_sound_and_reach_is_attained():
    x0 = np.array([[0.0, 10.0, 0.0], [0.0, 10.0, 0.0], [0.0, 10.0, 0.0]])
    lo = np.full((3, PRM.horizon), -np.inf)
    hi = np.full((3, PRM.horizon), np.inf)
    low, high = reach(x0, PRM)
    lo[0, 49] = high[0, 49] + 0.5  # out of reach by 0.5 m
    lo[1, 39], hi[1, 39] = 14.0, 13.0  # crossed by 1 m (both in reach): least 0.5 m
    lo[2, 49] = high[2, 49] - 1e-3  # just within reach: not flagged (the kernel decides)
    sure, least = surely_infeasible(x0, lo, hi, PRM)
    assert sure.tolist() == [True, True, False]
    np.testing.assert_allclose(least[:2], [0.5, 0.5])
    plan = solve_batched(x0, 20.0, lo, hi, PRM)
    assert plan.status.tolist() == [INFEASIBLE, INFEASIBLE, OPTIMAL]
    # the extreme plan is a real one: full acceleration reaches `high` (here v stays >= 0)
    assert plan.p[2, 50] >= lo[2, 49] - 1e-6


def test_batch_sizes_and_row_independence():
    x0, v_ref, lo, hi, _ = random_instances(21, seed=3, prm=PRM)  # not a multiple of the lanes
    whole = solve_batched(x0, v_ref, lo, hi, PRM)
    for e in (0, 7, 20):
        one = solve_batched(x0[e : e + 1], v_ref[e : e + 1], lo[e : e + 1], hi[e : e + 1], PRM)
        assert one.status[0] == whole.status[e]
        np.testing.assert_allclose(one.j[0], whole.j[e], atol=1e-12)
    empty = solve_batched(np.zeros((0, 3)), 20.0, lo[:0], hi[:0], PRM)
    assert empty.status.shape == (0,)
