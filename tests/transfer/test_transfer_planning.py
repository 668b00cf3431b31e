"""MLEMTRL's planners: batched value iteration and the LQR gain."""

from __future__ import annotations

import numpy as np
import pytest

from tram.transfer.planning import lqr_gain, riccati_iteration, value_iteration


def _two_state():
    # action 0 stays, action 1 switches; reward 1 for staying in state 1, else 0
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[1, 0, 1] = 1.0
    P[0, 1, 1] = P[1, 1, 0] = 1.0
    R = np.array([[0.0, 0.0], [1.0, 0.0]])
    return P, R


def test_two_state_by_hand():
    P, R = _two_state()
    g = 0.9
    res = value_iteration(P[None], R[None], gamma=g)
    # V(1) = 1 / (1 - g) = 10 (stay); V(0) = 0 + g V(1) = 9 (switch)
    assert np.allclose(res.values, [[9.0, 10.0]], atol=1e-8)
    assert res.policy.tolist() == [[1, 0]]
    # horizon 2, undiscounted: V_2(1) = 2, V_2(0) = 0 + 1 = 1; first-step policy switch / stay
    res = value_iteration(P[None], R, horizon=2)
    assert np.allclose(res.values, [[1.0, 2.0]]) and res.policy.tolist() == [[1, 0]]
    assert res.iterations == 2


def test_slippery_two_state_closed_form():
    # with slip e the chosen action's effect happens w.p. 1 - e, else the other's
    e, g = 0.2, 0.8
    P, R = _two_state()
    Ps = (1 - e) * P + e * P[:, ::-1]
    res = value_iteration(Ps[None], R, gamma=g)
    # stay in 1: V1 = 1 + g((1-e) V1 + e V0); switch in 0: V0 = g((1-e) V1 + e V0)
    M = np.array([[1 - g * e, -g * (1 - e)], [-g * e, 1 - g * (1 - e)]])
    assert np.allclose(res.values[0], np.linalg.solve(M, [0.0, 1.0]), atol=1e-8)


@pytest.mark.parametrize("kw", [{"gamma": 0.95}, {"horizon": 7}, {"horizon": 5, "gamma": 0.9}])
def test_batched_matches_per_model_loop(kw):
    rng = np.random.default_rng(0)
    m, s, a = 6, 5, 3
    P = rng.dirichlet(np.ones(s), size=(m, s, a))
    R = rng.random((m, s, a))
    batched = value_iteration(P, R, **kw)
    assert batched.values.shape == (m, s) and batched.policy.shape == (m, s)
    for i in range(m):
        one = value_iteration(P[i : i + 1], R[i : i + 1], **kw)
        assert np.allclose(batched.values[i], one.values[0], atol=1e-9)
        assert np.array_equal(batched.policy[i], one.policy[0])
    # the values satisfy Bellman's optimality equation (E.8) for the discounted case
    if "horizon" not in kw:
        Q = R + kw["gamma"] * np.einsum("msat,mt->msa", P, batched.values)
        assert np.allclose(Q.max(axis=2), batched.values, atol=1e-8)
        assert np.array_equal(Q.argmax(axis=2), batched.policy)


def test_value_iteration_bad_input():
    P, R = _two_state()
    with pytest.raises(ValueError, match="gamma"):
        value_iteration(P[None], R)
    with pytest.raises(ValueError, match="gamma"):
        value_iteration(P[None], R, gamma=1.0)
    with pytest.raises(ValueError, match="horizon"):
        value_iteration(P[None], R, horizon=0)
    with pytest.raises(ValueError, match=r"\(M, S, A, S\)"):
        value_iteration(P, R, gamma=0.9)


def _cartpole_like():
    dt = 0.02
    A = np.array([[1, dt, 0, 0], [0, 1, -0.7 * dt, 0], [0, 0, 1, dt], [0, 0, 15.8 * dt, 1]])
    B = np.array([[0.0], [0.98 * dt], [0.0], [-1.46 * dt]])
    return A, B, np.eye(4), np.array([[0.1]])


def test_lqr_closed_loop_stable_and_matches_riccati_iteration():
    A, B, Q, R = _cartpole_like()
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1  # open loop unstable
    K, P = lqr_gain(A, B, Q, R)
    assert K.shape == (1, 4)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1
    K_it, P_it = riccati_iteration(A, B, Q, R)
    assert np.allclose(K, K_it, rtol=1e-6, atol=1e-8)
    assert np.allclose(P, P_it, rtol=1e-6)
    # K = (R + B'PB)^-1 B'PA and P solves the ARE
    assert np.allclose(K, np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A))
    are = A.T @ P @ A - P - A.T @ P @ B @ K + Q
    assert np.allclose(are, 0.0, atol=1e-8 * np.abs(P).max())


def test_lqr_scalar():
    # x' = 2x + u, Q = R = 1: P = 2 + sqrt(5) (from P^2 - 4P - 1 = 0), K = 2P / (1 + P)
    K, P = lqr_gain(2.0, 1.0, 1.0, 1.0)
    p = 2 + np.sqrt(5)
    assert P[0, 0] == pytest.approx(p) and K[0, 0] == pytest.approx(2 * p / (1 + p))
    assert abs(2 - K[0, 0]) < 1


def test_lqr_not_stabilisable_is_refused():
    # two undamped oscillators (explicit Euler: growing), only the first one actuated
    dt = 0.03
    A = np.block([[np.eye(2), dt * np.eye(2)], [-dt * 20 * np.eye(2), np.eye(2)]])
    B = np.array([[0.0], [0.0], [dt], [0.0]])
    Q, R = np.diag([0.5, 0.5, 0.0, 0.0]), np.array([[0.05]])
    with pytest.raises(ValueError, match="stabilisable"):
        lqr_gain(A, B, Q, R)
    with pytest.raises(ValueError, match="stabilisable"):
        riccati_iteration(A, B, Q, R, max_iter=20_000)
    # coupled, so the one motor reaches both; Q without velocity cost (dm_control's lqr)
    A[2:, :2] = -dt * np.array([[30.0, -10.0], [-10.0, 20.0]])
    K, _ = lqr_gain(A, B, Q, R)
    K_it, _ = riccati_iteration(A, B, Q, R)
    assert np.allclose(K, K_it, rtol=1e-5, atol=1e-8)


def test_lqr_gain_beats_every_perturbed_gain_in_a_brute_force_rollout():
    """The DARE gain's cost, summed along a long rollout from x0, is x0' P x0 and no random
    perturbation of K does better (brute force, not the Riccati algebra)."""
    rng = np.random.default_rng(7)
    A = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.1], [0.05, 0.0, 0.98]])
    B = np.array([[0.0], [0.0], [0.1]])
    Q, R = np.diag([1.0, 0.5, 0.1]), np.array([[0.2]])
    K, P = lqr_gain(A, B, Q, R)

    def cost(G, x0, steps=3000):
        x, total = x0.copy(), 0.0
        for _ in range(steps):
            u = -G @ x
            total += x @ Q @ x + u @ R @ u
            x = A @ x + B @ u
        return total

    for _ in range(5):
        x0 = rng.standard_normal(3)
        best = cost(K, x0)
        assert best == pytest.approx(x0 @ P @ x0, rel=1e-8)
        for scale in (1e-3, 1e-2, 1e-1):
            G = K + scale * rng.standard_normal(K.shape)
            if np.max(np.abs(np.linalg.eigvals(A - B @ G))) < 1:
                assert cost(G, x0) >= best - 1e-9
