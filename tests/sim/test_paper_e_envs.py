"""Paper E's task families (tram/sim/paper_e): Chain against its true model, CartPole against
gymnasium's own CartPoleEnv, the LQR step against its linear model and dm_control's reward,
box actions, and determinism by (seed, episode)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.envs.classic_control.cartpole import CartPoleEnv as GymCartPole

from tram.contract import plugins
from tram.contract.envs import env_kinds
from tram.sim.paper_e.cartpole import CartPoleEnv, CartPoleParams, CartPoleVecEnv
from tram.sim.paper_e.chain import ChainParams, ChainVecEnv
from tram.sim.paper_e.lqr import (
    SPHERE_MASS,
    LqrEnv,
    LqrParams,
    LqrVecEnv,
    cost_matrices,
    linear_model,
    mass_matrix,
)


def test_the_plugin_registers_three_flat_kinds_counting_steps():
    assert plugins.plugins()["paperE"].rng_blocks == (3,)
    kinds = env_kinds()
    for name, actions in (("chain", "discrete"), ("cartpole", "discrete"), ("lqr", "box")):
        kind = kinds[name]
        assert (kind.actions, kind.observation_form, kind.time_unit) == (actions, "flat", "steps")
        assert set(kind.observations) == {"state"}
        params = kind.resolve({})
        assert kind.resolve(params) == params  # resolved params name the task
    assert kinds["chain"].outcomes.terminal == () and kinds["chain"].outcomes.labels == ("horizon",)
    assert kinds["cartpole"].outcomes.terminal == ("fallen",)
    assert kinds["cartpole"].outcomes.truncations == ("horizon",)
    assert kinds["lqr"].outcomes.truncations == ("horizon",)


# --- Chain ----------------------------------------------------------------------------------
@pytest.mark.parametrize("slip", [0.0, 0.2, 0.5])
def test_chain_transitions_and_rewards_follow_its_true_model(slip):
    params = ChainParams(slip=slip, horizon=10)
    P, R = params.model()
    assert np.allclose(P.sum(axis=2), 1.0)
    E = 20_000
    env = ChainVecEnv(params, num_envs=E, seed=3, observation="state")
    obs, _ = env.reset()
    counts, r_sum = np.zeros_like(P), np.zeros_like(R)
    draws = np.random.default_rng(0)
    for _ in range(params.horizon):
        s = obs.argmax(1)
        a = draws.integers(0, 2, E)
        obs, r, term, trunc, info = env.step(a)
        s2 = info["final_obs"].argmax(1)
        np.add.at(counts, (s, a, s2), 1)
        np.add.at(r_sum, (s, a), r)
        assert not term.any()
    assert trunc.all() and (info["outcome"] == 1).all()
    n = counts.sum(axis=2)
    seen = n > 500
    freq = counts / np.maximum(n, 1)[..., None]
    assert seen.sum() >= 8
    assert np.abs(freq - P)[seen].max() < 0.03
    assert np.abs(r_sum / np.maximum(n, 1) - R)[seen].max() < 0.3


def test_chain_refuses_a_slip_outside_the_papers_range_and_bad_actions():
    with pytest.raises(ValueError, match="slip must be in"):
        ChainParams(slip=0.7)
    env = ChainVecEnv(ChainParams(), num_envs=2)
    env.reset()
    with pytest.raises(ValueError, match="actions must be in"):
        env.step(np.array([0, 2]))


# --- CartPole -------------------------------------------------------------------------------
def _gym_cartpole(p: CartPoleParams) -> GymCartPole:
    g = GymCartPole()
    g.gravity, g.masscart, g.masspole, g.length = p.gravity, p.masscart, p.masspole, p.length
    g.total_mass = g.masspole + g.masscart
    g.polemass_length = g.masspole * g.length
    g.force_mag, g.tau = p.force_mag, p.tau
    g.x_threshold, g.theta_threshold_radians = p.x_threshold, p.theta_threshold_radians
    return g


@pytest.mark.parametrize(
    "params",
    [
        CartPoleParams(),
        CartPoleParams(length=0.8, masspole=0.3, masscart=1.7, gravity=11.0, force_mag=7.0),
        CartPoleParams(length=0.3, masspole=0.05, masscart=0.6, tau=0.01, force_mag=12.0),
    ],
)
def test_cartpole_steps_as_gymnasiums_cartpole(params):
    E = 16
    env = CartPoleVecEnv(params, num_envs=E, seed=5, observation="state")
    env.reset()
    gyms = [_gym_cartpole(params) for _ in range(E)]
    for g, x0 in zip(gyms, env.sim.state.vector()):
        g.reset(seed=0)
        g.state = x0.copy()
    draws = np.random.default_rng(1)
    alive = np.ones(E, bool)
    for _ in range(60):
        a = draws.integers(0, 2, E)
        obs, r, term, trunc, info = env.step(a)
        for i in np.nonzero(alive)[0]:
            g_obs, g_r, g_term, g_trunc, _ = gyms[i].step(int(a[i]))
            np.testing.assert_allclose(info["final_obs"][i], g_obs, rtol=0, atol=0)
            if not term[i]:
                np.testing.assert_allclose(env.sim.state.vector()[i], gyms[i].state, atol=1e-12)
            assert (r[i], bool(term[i])) == (g_r, g_term)
        alive &= ~term
    assert not alive.all()  # some fell: the threshold was compared too


def test_cartpole_truncates_at_its_horizon_and_resets_the_slot():
    env = CartPoleVecEnv(CartPoleParams(horizon=3, x_threshold=100.0, theta_threshold_radians=10.0))
    env.reset()
    for _ in range(2):
        _, _, term, trunc, _ = env.step(np.array([1]))
        assert not (term.any() or trunc.any())
    _, r, term, trunc, info = env.step(np.array([1]))
    assert trunc.all() and not term.any() and info["episode_return"][0] == 3.0
    assert info["next_episode_index"][0] == 1 and info["episode_time"][0] == 3.0


# --- LQR ------------------------------------------------------------------------------------
@pytest.mark.parametrize("preset", ["lqr_2_1", "lqr_6_2"])
def test_lqr_step_is_its_linear_model_and_its_reward_dm_controls(preset):
    params = LqrParams.preset(preset, task_seed=7)
    n, m = params.n_bodies, params.n_actuators
    assert len(params.stiffness) == n and all(15.0 <= k <= 25.0 for k in params.stiffness)
    A, B = linear_model(params)
    Q, Rm = cost_matrices(params)
    E = 8
    env = LqrVecEnv(params, num_envs=E, seed=1, observation="state")
    obs, _ = env.reset()
    assert obs.shape == (E, 2 * n) and env.action_space.shape == (E, m)
    np.testing.assert_allclose(np.linalg.norm(obs[:, :n], axis=1), np.sqrt(2.0))
    assert (obs[:, n:] == 0).all()
    draws = np.random.default_rng(2)
    for _ in range(5):
        u = draws.normal(size=(E, m))
        x = obs
        obs, r, term, trunc, _ = env.step(u)
        np.testing.assert_allclose(obs, x @ A.T + u @ B.T, rtol=0, atol=1e-12)
        q = obs[:, :n]
        expected = 1.0 - 0.5 * (q * q).sum(1) - 0.05 * (u * u).sum(1)
        np.testing.assert_allclose(r, expected, rtol=0, atol=1e-12)
        quad = 1.0 - np.einsum("ei,ij,ej->e", obs, Q, obs) - np.einsum("ei,ij,ej->e", u, Rm, u)
        np.testing.assert_allclose(r, quad, rtol=0, atol=1e-12)


def test_lqr_mass_matrix_is_dm_controls_nested_chain_of_spheres():
    params = LqrParams(n_bodies=2, n_actuators=1, stiffness=(20.0, 20.0))
    assert abs(SPHERE_MASS - 4.18879) < 1e-5
    np.testing.assert_allclose(
        mass_matrix(params), SPHERE_MASS * np.array([[2.0, 1.0], [1.0, 1.0]])
    )
    A, B = linear_model(params)
    assert A.shape == (4, 4) and B.shape == (4, 1)
    assert B[1, 0] < 0 < B[0, 0]  # pushing joint 0 moves body 1 back relative to body 0


def test_lqr_task_is_its_params():
    drawn = LqrParams(task_seed=3)
    again = LqrParams.from_dict(drawn.to_dict())
    assert again == drawn and again.stiffness == drawn.stiffness
    assert LqrParams(task_seed=4).stiffness != drawn.stiffness
    explicit = LqrParams(stiffness=(16.0, 24.0))
    assert explicit.task_seed is None and explicit.stiffness == (16.0, 24.0)
    with pytest.raises(ValueError, match="name different tasks"):
        LqrParams(stiffness=(16.0, 24.0), task_seed=3)
    with pytest.raises(ValueError, match="needs 2 positive values"):
        LqrParams(stiffness=(16.0,))


def test_lqr_box_actions_have_shape_e_by_m():
    params = LqrParams.preset("lqr_6_2", task_seed=0)
    env = LqrVecEnv(params, num_envs=3)
    env.reset()
    env.step(np.zeros((3, 2)))
    for bad in (np.zeros(3), np.zeros((3, 1)), np.zeros((2, 2)), np.full((3, 2), np.nan)):
        with pytest.raises(ValueError):
            env.step(bad)
    single = LqrEnv(params, seed=0)
    obs, _ = single.reset(seed=0)
    obs2, r, term, trunc, info = single.step([0.5, -0.5])
    assert obs2.shape == (12,) and isinstance(r, float) and info["episode_steps"] == 1


def test_lqr_truncates_at_its_horizon():
    env = LqrVecEnv(LqrParams(horizon=2), num_envs=2)
    env.reset()
    env.step(np.zeros((2, 1)))
    _, _, term, trunc, info = env.step(np.zeros((2, 1)))
    assert trunc.all() and not term.any() and (info["outcome"] == 2).all()


# --- determinism ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "vec, single, params, action",
    [
        (CartPoleVecEnv, CartPoleEnv, CartPoleParams(), 1),
        (LqrVecEnv, LqrEnv, LqrParams(task_seed=1), np.array([0.3])),
    ],
)
def test_an_episode_is_a_function_of_seed_and_episode_index(vec, single, params, action):
    a = vec(params, num_envs=4, seed=11)
    b = vec(params, num_envs=2, seed=11)
    obs_a, _ = a.reset()
    obs_b, _ = b.reset(options={"episode_start": 2})
    np.testing.assert_array_equal(obs_a[2:], obs_b)
    one = single(params, seed=0)
    obs_1, info = one.reset(seed=11, options={"episode_index": 3})
    assert info["episode_index"] == 3
    np.testing.assert_array_equal(obs_1, obs_a[3])
    other = vec(params, num_envs=4, seed=12)
    assert not np.array_equal(other.reset()[0], obs_a)
    steps = 5
    acts = np.stack([np.asarray(action)] * 4) if np.ndim(action) else np.full(4, action)
    for _ in range(steps):
        obs_a, *_ = a.step(acts)
        obs_1, *_ = one.step(action)
    np.testing.assert_array_equal(obs_1, obs_a[3])


def test_chain_slips_are_a_function_of_seed_and_episode():
    p = ChainParams(slip=0.5)
    a, b = ChainVecEnv(p, num_envs=6, seed=2), ChainVecEnv(p, num_envs=3, seed=2)
    a.reset()
    b.reset(options={"episode_start": 3})
    for _ in range(10):
        oa, *_ = a.step(np.zeros(6, np.int64))
        ob, *_ = b.step(np.zeros(3, np.int64))
        np.testing.assert_array_equal(oa[3:], ob)
