"""Paper B's intersection (tram/sim/stg/paper_b): the MPC ego follows its plan, an infeasible
plan sets p_crash = 1, applies the fallback and is counted, a solver exception never escapes,
the sliding-mode ego is the STG simulator's, the reward B.18 by hand, the observation B.9."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tram.control.mpc import INFEASIBLE, OPTIMAL, fallback_plan, p_comf, solve_batched
from tram.sim.stg.core import STGSim
from tram.sim.stg.observation import observe as observe_a5
from tram.sim.stg.paper_b import PaperBParams, PaperBSim, PaperBVecEnv
from tram.sim.stg.paper_b.core import observe as observe_b9
from tram.sim.stg.paper_b.reward import b18, decision_reward, realised_comfort
from tram.sim.stg.params import STGParams

TAKE_WAY_ACTION = 0  # keep set speed -> take way (B.6)


class Recorder:
    """solve_batched that keeps every plan it returns."""

    def __init__(self, solve=solve_batched):
        self.plans, self.solve = [], solve

    def __call__(self, *args):
        plan = self.solve(*args)
        self.plans.append(plan)
        return plan


def _one_car_scene(sim: PaperBSim, ego_p, ego_v, car_p, car_v):
    """Overwrite the batch's state: ego at ego_p (m to go) with ego_v, one car on road 0."""
    s = sim.state
    E = s.ego_p.shape[0]
    s.ego_p[:], s.ego_v[:], s.ego_a[:] = ego_p, ego_v, 0.0
    s.alive[:] = False
    s.alive[:, 0] = True
    s.lane[:] = 0
    s.p[:] = 1e3
    s.p[:, 0], s.v[:, 0], s.v_set[:, 0] = car_p, car_v, car_v
    s.intention[:, 0] = 0  # take way: it keeps its speed
    s.substep[:], s.steps[:] = 0, 0
    assert E >= 1


def test_mpc_ego_moves_along_its_plan():
    prm = PaperBParams(ego_controller="mpc")
    rec = Recorder()
    sim = PaperBSim(prm, num_envs=8, seed=3, solve=rec)
    sim.reset_slots(np.arange(8), np.arange(8))
    p0, v0 = sim.state.ego_p.copy(), sim.state.ego_v.copy()
    sim.step(np.zeros(8, dtype=np.int64))
    plan = rec.plans[0]
    assert len(rec.plans) == 1  # replan_every = 0: one solve per decision, all envs at once
    k = prm.substeps
    ok = sim.state.substep == k  # no episode ended inside the decision
    assert ok.any()
    np.testing.assert_allclose(p0[ok] - sim.state.ego_p[ok], plan.p[ok, k] - plan.p[ok, 0])
    np.testing.assert_allclose(sim.state.ego_v[ok], np.maximum(plan.v[ok, k], 0.0))
    np.testing.assert_allclose(sim.state.ego_a[ok], plan.a[ok, k])
    assert (plan.status[ok] == OPTIMAL).any()
    assert np.allclose(plan.v[:, 0], v0)


def test_replan_every_resolves_inside_a_decision():
    prm = PaperBParams(ego_controller="mpc", replan_every=2)
    rec = Recorder()
    sim = PaperBSim(prm, num_envs=4, seed=1, solve=rec)
    sim.reset_slots(np.arange(4), np.arange(4))
    sim.step(np.zeros(4, dtype=np.int64))
    assert len(rec.plans) == 3  # at the decision, then after physics steps 2 and 4 of 6
    assert (sim.state.plan_k[sim.state.substep == 6] == 2).all()  # two steps into the last plan


def test_infeasible_take_way_sets_p_crash_applies_the_fallback_and_is_counted():
    prm = PaperBParams(ego_controller="mpc", alpha=0.3)
    rec = Recorder()
    sim = PaperBSim(prm, num_envs=2, seed=0, solve=rec)
    sim.reset_slots(np.arange(2), np.arange(2))
    # a car 2 m before its crossing at 10 m/s is in the intersection now; ego 20 m before it
    # cannot be 3 m past it (B.6) within the horizon's first steps: infeasible
    _one_car_scene(sim, ego_p=20.0, ego_v=10.0, car_p=2.0, car_v=10.0)
    outcome, reward = sim.step(np.full(2, TAKE_WAY_ACTION))
    plan = rec.plans[0]
    assert (plan.status == INFEASIBLE).all()
    np.testing.assert_array_equal(sim.terms["p_crash"], [1.0, 1.0])
    assert (sim.state.infeasible_plans == 1).all() and (sim.state.failed_plans == 0).all()
    x0 = np.array([[0.0, 10.0, 0.0]] * 2)
    fp, fv, fa, fj = fallback_plan(x0, prm.mpc)
    k = prm.substeps
    np.testing.assert_allclose(20.0 - sim.state.ego_p, fp[:, k])  # braking, as the fallback
    np.testing.assert_allclose(sim.state.ego_v, fv[:, k])
    assert (sim.state.ego_v < 10.0).all()
    comfort = p_comf(fa, fj, prm.mpc)
    np.testing.assert_allclose(sim.terms["p_comf"], comfort)
    assert (outcome == 0).all()
    dtau = prm.decision_period  # tau = t_pred + dtau: the crash factor is 1, comfort dtau / tau
    np.testing.assert_allclose(reward, -(0.3 * 1.0 + 0.7 * comfort * dtau / dtau))
    np.testing.assert_allclose(sim.state.t_pred, [0.0, 0.0])
    # the next decision, still infeasible: (tau - t_pred) = 2 dtau halves the crash term
    sim.state.p[:, 0] = 1.0
    sim.state.v[:, 0] = 1.0
    _, reward2 = sim.step(np.full(2, TAKE_WAY_ACTION))
    assert (rec.plans[1].status == INFEASIBLE).all()
    np.testing.assert_allclose(
        reward2, -(0.3 * 0.5 + 0.7 * sim.terms["p_comf"] * dtau / (2 * dtau))
    )
    assert (sim.state.infeasible_plans == 2).all()
    np.testing.assert_allclose(sim.state.t_pred, [0.0, 0.0])  # the first prediction's time


def test_a_solver_exception_is_a_failed_plan_not_an_error():
    def broken(*args):
        raise FloatingPointError("the solver blew up")

    prm = PaperBParams(ego_controller="mpc")
    rec = Recorder(broken)
    env = PaperBVecEnv(prm, num_envs=4, seed=0)
    env.sim.solve = rec
    env.reset()
    for _ in range(400):  # every decision fails; episodes end (collision or timeout) and reset
        _, _, term, trunc, info = env.step(np.zeros(4, dtype=np.int64))
        np.testing.assert_array_equal(info["p_crash"], np.ones(4))
        done = term | trunc
        if done.any():
            break
    assert rec.plans == []  # the recorder never returned: every call raised
    assert done.any()
    steps = info["episode_steps"][done]
    np.testing.assert_array_equal(info["episode_values"]["failed_plans"][done], steps)
    np.testing.assert_array_equal(info["episode_values"]["infeasible_plans"][done], 0)


def test_sliding_mode_ego_is_the_stg_simulators():
    fields = {"dt_physics": 1 / 30, "substeps": 6, "crossings": 2, "invalid_action": "mask"}
    a = STGSim(STGParams(**fields), num_envs=16, seed=5)
    b = PaperBSim(PaperBParams(ego_controller="sliding_mode", **fields), num_envs=16, seed=5)
    for sim in (a, b):
        sim.reset_slots(np.arange(16), np.arange(16))
    rng = np.random.default_rng(0)
    for _ in range(20):
        act = rng.integers(0, 6, 16)
        out_a, _ = a.step(act)
        out_b, _ = b.step(act)
        np.testing.assert_array_equal(out_a, out_b)
        np.testing.assert_allclose(a.state.ego_p, b.state.ego_p)
        np.testing.assert_allclose(a.state.p, b.state.p)
        np.testing.assert_array_equal(b.terms["p_crash"], 0.0)
        if (out_a != 0).any():
            break
    assert (b.state.infeasible_plans == 0).all()


def test_b18_by_hand():
    got = b18(
        p_crash=np.array([0.0, 1.0, 1.0]),
        p_comfort=np.array([0.2, 0.0, 0.1]),
        tau=np.array([1.0, 0.4, 0.6]),
        t_pred=np.array([math.nan, 0.2, 0.2]),
        dtau=0.2,
        alpha=0.3,
    )
    # env 0: no crash, comfort 0.2 dtau / tau = 0.04, weight 0.7; env 1: tau - t_pred = dtau:
    # crash factor 1; env 2: tau - t_pred = 2 dtau: 1/2, comfort 0.1 x 0.2 / 0.6
    np.testing.assert_allclose(got, [-0.028, -0.3, -(0.15 + 0.7 * 0.1 * 0.2 / 0.6)])
    r = decision_reward(
        np.array([True, False, False, False]),
        np.array([False, True, False, False]),
        np.array([False, False, True, False]),
        np.array([-5.0, -5.0, -5.0, -0.25]),
        1.0,
        -1.0,
        0.5,
    )
    np.testing.assert_allclose(r, [1.0, -1.0, 0.5, -0.25])  # §5.4's terminal rewards


def test_realised_comfort_by_hand():
    prm = PaperBParams()
    # a = 0, 1, 1 at dt = 0.5: jerks 2, 0; sum a^2 + j^2 = 2 + 4 = 6; sigma for N = 2 with
    # a_max 5 and the jerk scale 10: 25 x 3 / 2 + 100 = 137.5; p_comf = 6 / (137.5 x 2)
    got = realised_comfort(np.array([[0.0, 1.0, 1.0]]), 0.5, prm.mpc)
    np.testing.assert_allclose(got, [6.0 / (137.5 * 2)])


def test_observation_is_b9_the_a5_without_predicted_accelerations():
    prm = PaperBParams(crossings=2)
    sim = PaperBSim(prm, num_envs=5, seed=2)
    sim.reset_slots(np.arange(5), np.arange(5))
    full, *_ = observe_a5(sim.state, prm, sim.controller, "observed")
    b9, *_ = observe_b9(sim.state, prm, sim.controller, "observed")
    assert b9.shape == (5, 4 + 5 * prm.n_obs_cars)
    np.testing.assert_array_equal(b9[:, :4], full[:, :4])
    np.testing.assert_array_equal(b9[:, 4:], full[:, 4 + prm.n_actions :])


def test_params_defaults_and_checks():
    prm = PaperBParams()
    assert prm.dt_physics == pytest.approx(1 / 30) and prm.decision_period == pytest.approx(0.2)
    assert prm.limit_substeps == 750 and prm.invalid_action == "mask"
    assert (prm.r_success, prm.r_collision, prm.r_timeout) == (1.0, -1.0, 0.5)
    assert prm.mpc.dt == prm.dt_physics and prm.mpc.horizon == 100 and prm.beta == 0.5
    assert PaperBParams.from_dict(prm.to_dict()) == prm
    with pytest.raises(ValueError, match="ego_controller"):
        PaperBParams(ego_controller="pid")
    with pytest.raises(ValueError, match="alpha"):
        PaperBParams(alpha=1.5)
    with pytest.raises(ValueError, match="unknown STGParams key"):
        PaperBParams.from_dict({"beta": 0.5})
