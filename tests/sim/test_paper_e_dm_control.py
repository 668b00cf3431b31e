"""tram's LQR task (tram/sim/paper_e/lqr.py) side by side with DeepMind Control Suite's own
`lqr` domain (dm_control `suite.load("lqr", "lqr_2_1" | "lqr_6_2")`, MuJoCo underneath).

Each case loads a dm_control task from a seed, reads the task's stiffness from its compiled
model (`jnt_stiffness`; dm_control draws it from its RandomState, which tram's `task_seed` does
not reproduce, so tram gets it as an explicit `stiffness`), copies dm_control's initial state
(qpos, qvel after reset) into tram's simulator, and applies the same random actions to both.

What holds (measured with dm_control 1.0.54 / mujoco 4.2.0, seeds 0-4, 200 steps; the test
also passes with dm_control 1.0.20 / mujoco 3.1.6, the extra's minimum versions):
- The model has no structural difference from tram's reading: MuJoCo's Euler integrator with
  zero damping is exactly the semi-implicit step v' = v + dt M^-1 (-K q + u), q' = q + dt v';
  armature, damping and friction loss are 0, constraints (so contacts) are disabled, gravity is
  orthogonal to the slide axis, the tendons are visual (stiffness 0), motors have gear 1 and no
  control range, one physics step per action (control timestep = timestep = 0.03). dm_control's
  "legacy" step (mj_step2 then mj_step1) integrates the same way; it only moves where the
  forward pass is recomputed.
- Each body's mass equals tram's SPHERE_MASS bit for bit; the stiffness round-trips exactly.
- MuJoCo's full inertia matrix (mj_fullM) equals tram's mass_matrix: exactly for lqr_2_1,
  to 3.6e-15 (one ulp of 6 m = 25.1) for lqr_6_2.
- Over 200 steps the joint positions agree to 7e-15, the velocities to 3e-14, tram's
  linear_model x' = A x + B u to 3e-14, and the rewards (dm_control's, from the positions after
  the step and the applied control) to 4e-15: float64 rounding, accumulating over the steps.
- dm_control's termination (|state| < 1e-6, discount 0) and tram's "converged" outcome come on
  the same step under a stabilising feedback.
- The initial state follows the same law (|q| = sqrt(2), v = 0), but not the same draw: tram's
  counter RNG is not dm_control's RandomState.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import scipy.linalg as scipy_linalg

# no rendering here: keeps dm_control from probing GLFW (a warning where there is no display)
os.environ.setdefault("MUJOCO_GL", "disable")
pytest.importorskip("dm_control")
mujoco = pytest.importorskip("mujoco")

from dm_control import suite  # noqa: E402

from tram.sim.paper_e.lqr import (  # noqa: E402
    SPHERE_MASS,
    LqrOutcome,
    LqrParams,
    LqrVecEnv,
    initial_positions,
    linear_model,
    mass_matrix,
    reward,
)

PRESETS = ["lqr_2_1", "lqr_6_2"]
SEEDS = [0, 1, 2]
STEPS = 200
# Tolerances a few times above the largest difference measured (seeds 0-4, 200 steps):
Q_TOL = 3e-14  # positions: 6.9e-15
V_TOL = 1e-13  # velocities: 3.0e-14
LIN_TOL = 1e-13  # linear_model's state against MuJoCo's: 2.6e-14
R_TOL = 2e-14  # rewards: 4.0e-15
M_TOL = 1e-14  # inertia matrix: 0 (lqr_2_1), 3.6e-15 (lqr_6_2)


def _dm_env(preset: str, seed: int):
    return suite.load("lqr", preset, task_kwargs={"random": seed})


def _params(physics, **overrides) -> LqrParams:
    model = physics.model
    return LqrParams(
        n_bodies=int(model.nv),
        n_actuators=int(model.nu),
        stiffness=tuple(float(k) for k in model.jnt_stiffness),
        **overrides,
    )


def _full_inertia(physics) -> np.ndarray:
    model, data = physics.model.ptr, physics.data.ptr
    dense = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, dense)  # newer bindings: (m, d, dst) (mujoco 4.2)
    except TypeError:
        mujoco.mj_fullM(model, dense, data.qM)  # older bindings: (m, dst, M)
    return dense


def _tram_env_at(params: LqrParams, physics) -> LqrVecEnv:
    """A tram env of one, its state set to dm_control's."""
    env = LqrVecEnv(params, num_envs=1, seed=0, observation="state")
    env.reset()
    env.sim.state.q[:] = physics.data.qpos
    env.sim.state.v[:] = physics.data.qvel
    return env


@pytest.mark.parametrize("preset", PRESETS)
def test_dm_controls_lqr_model_is_trams_reading(preset):
    env = _dm_env(preset, seed=0)
    env.reset()
    physics = env.physics
    model = physics.model
    n, m = int(model.nv), int(model.nu)
    assert (n, m) == (LqrParams.preset(preset).n_bodies, LqrParams.preset(preset).n_actuators)
    # one physics step of 0.03 per action
    assert model.opt.timestep == 0.03 and env.control_timestep() == 0.03
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    # nothing beyond the springs and the motors acts on the joints
    assert (model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE).all()
    assert (model.dof_damping == 0).all() and (model.dof_armature == 0).all()
    assert (model.dof_frictionloss == 0).all() and (model.qpos_spring == 0).all()
    assert (model.tendon_stiffness == 0).all() and (model.tendon_damping == 0).all()
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    assert np.allclose(model.jnt_axis, [0.0, 1.0, 0.0]) and model.opt.gravity[1] == 0.0
    assert (model.actuator_trnid[:, 0] == np.arange(m)).all()  # motor j drives joint j
    assert (model.actuator_gear[:, 0] == 1).all() and not model.actuator_ctrllimited.any()
    # the masses and the inertia matrix of the nested slides
    assert (model.body_mass[1:] == SPHERE_MASS).all()
    params = _params(physics)
    assert params.stiffness == tuple(model.jnt_stiffness)
    assert all(15.0 <= k <= 25.0 for k in params.stiffness)
    np.testing.assert_allclose(_full_inertia(physics), mass_matrix(params), rtol=0, atol=M_TOL)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("preset", PRESETS)
def test_trams_lqr_steps_and_rewards_are_dm_controls(preset, seed):
    dm = _dm_env(preset, seed)
    first = dm.reset()
    physics = dm.physics
    params = _params(physics)
    n, m = params.n_bodies, params.n_actuators
    np.testing.assert_allclose(_full_inertia(physics), mass_matrix(params), rtol=0, atol=M_TOL)
    # dm_control's initial state: on the sphere |q| = sqrt(2), at rest (tram's law too)
    q0, v0 = physics.data.qpos.copy(), physics.data.qvel.copy()
    assert math.isclose(np.linalg.norm(q0), math.sqrt(2.0)) and (v0 == 0).all()
    np.testing.assert_array_equal(first.observation["position"], q0)
    tram_q0 = initial_positions(params, seed, np.arange(4))
    np.testing.assert_allclose(np.linalg.norm(tram_q0, axis=1), math.sqrt(2.0))

    env = _tram_env_at(params, physics)
    A, B = linear_model(params)
    x_lin = np.concatenate([q0, v0])
    draws = np.random.default_rng(seed)
    for _ in range(STEPS):
        u = draws.normal(size=m)
        ts = dm.step(u)
        obs, r, term, trunc, _ = env.step(u[None])
        q, v = physics.data.qpos, physics.data.qvel
        np.testing.assert_array_equal(ts.observation["position"], q)
        np.testing.assert_array_equal(ts.observation["velocity"], v)
        np.testing.assert_allclose(obs[0, :n], q, rtol=0, atol=Q_TOL)
        np.testing.assert_allclose(obs[0, n:], v, rtol=0, atol=V_TOL)
        x_lin = A @ x_lin + B @ u
        np.testing.assert_allclose(x_lin, np.concatenate([q, v]), rtol=0, atol=LIN_TOL)
        # dm_control's reward reads the positions after the step and the control applied
        assert abs(r[0] - ts.reward) <= R_TOL
        assert abs(reward(params, q, u) - ts.reward) <= R_TOL
        assert not (term[0] or ts.last())


@pytest.mark.parametrize("preset", PRESETS)
def test_dm_controls_termination_is_trams_converged_outcome(preset):
    """A stabilising LQR feedback (on tram's linear_model, Q = I, R = 1e-4 I) drives both to
    |x| < 1e-6: dm_control ends the episode (discount 0) on the very step tram reports
    "converged" (lqr_2_1 seed 0: step 670; lqr_6_2: step 3035)."""
    dm = _dm_env(preset, seed=0)
    dm.reset()
    physics = dm.physics
    params = _params(physics, horizon=100_000)
    env = _tram_env_at(params, physics)
    A, B = linear_model(params)
    R = 1e-4 * np.eye(params.n_actuators)
    P = scipy_linalg.solve_discrete_are(A, B, np.eye(2 * params.n_bodies), R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    x = np.concatenate([physics.data.qpos, physics.data.qvel])
    for step in range(1, 10_000):
        u = -K @ x
        ts = dm.step(u)
        _, r, term, _, info = env.step(u[None])
        x = np.concatenate([physics.data.qpos, physics.data.qvel])
        assert abs(r[0] - ts.reward) <= R_TOL
        assert bool(term[0]) == ts.last(), f"step {step}: |x| = {np.linalg.norm(x):.3g}"
        if ts.last():
            break
    assert ts.last() and ts.discount == 0.0 and info["outcome"][0] == LqrOutcome.CONVERGED
    assert np.linalg.norm(x) < 1e-6 and step > 10
    np.testing.assert_allclose(info["final_obs"][0], x, rtol=0, atol=1e-13)
