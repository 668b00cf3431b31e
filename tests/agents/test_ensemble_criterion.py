"""The confidence criterion of Ensemble RPF (Paper C eq. C.6) on hand-built Q ensembles: the
coefficient of variation, masking, the fallback a_safe, the guard for a mean near 0, and the
per-episode values the agent reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tram.agents.ensemble.criterion import coefficient_of_variation, confident_actions

A_SAFE = 6


def ensemble(means, spreads):
    """K = 4 members whose Q has exactly the given mean and population sd per (env, action):
    members mean +- sd (two each)."""
    means, spreads = np.asarray(means, float), np.asarray(spreads, float)
    signs = np.array([1, -1, 1, -1], float).reshape(4, 1, 1)
    return means[None] + signs * spreads[None]


def test_cv_is_population_sd_over_abs_mean():
    q = ensemble([[0.5, -0.4]], [[0.05, 0.1]])
    cv, mean = coefficient_of_variation(q)
    np.testing.assert_allclose(mean, [[0.5, -0.4]])
    np.testing.assert_allclose(cv, [[0.1, 0.25]])  # |mean|: a negative mean is not "confident"
    np.testing.assert_allclose(cv, q.std(0) / np.abs(q.mean(0)))


def test_argmax_of_mean_among_confident_available_actions_else_a_safe():
    means = [
        [0.9, 0.8, 0.1],  # best mean too uncertain -> second best
        [0.9, 0.8, 0.1],  # best confident action masked -> the only other confident
        [0.9, 0.8, 0.1],  # every confident action masked -> a_safe
        [0.9, 0.8, 0.1],
    ]  # nothing confident -> a_safe
    spreads = [[0.45, 0.08, 0.001], [0.01, 0.08, 0.001], [0.45, 0.01, 0.001], [0.45, 0.4, 0.5]]
    mask = np.array([[1, 1, 1], [0, 1, 1], [1, 0, 0], [1, 1, 1]], bool)
    d = confident_actions(ensemble(means, spreads), mask, 0.2, A_SAFE)
    np.testing.assert_array_equal(d.action, [1, 1, A_SAFE, A_SAFE])
    np.testing.assert_array_equal(d.fallback, [False, False, True, True])
    # chosen action's c_v; under a_safe the least uncertain *available* action's
    np.testing.assert_allclose(d.cv_chosen, [0.1, 0.1, 0.5, 0.4 / 0.8])
    assert (d.cv_chosen[2:] >= 0.2).all()


def test_threshold_is_strict_and_inf_is_no_criterion():
    q = ensemble([[0.5, 0.25]], [[0.125, 0.0078125]])  # c_v 0.25 and 0.03125, exact in binary
    assert coefficient_of_variation(q)[0][0, 0] == 0.25
    assert confident_actions(q, None, 0.25, A_SAFE).action[0] == 1  # 0.25 < 0.25 is false
    assert confident_actions(q, None, 0.2500001, A_SAFE).action[0] == 0
    huge = ensemble([[0.5, 0.4]], [[50.0, 50.0]])
    d = confident_actions(huge, np.array([[False, True]]), math.inf, A_SAFE)
    assert d.action[0] == 1 and not d.fallback[0]  # inf: argmax of the mean over available


def test_guard_near_zero_mean_is_finite_and_conservative():
    q = ensemble([[0.0, 1e-9, 0.5]], [[0.001, 0.001, 0.01]])
    cv, _ = coefficient_of_variation(q, cv_mean_floor=0.01)
    np.testing.assert_allclose(cv, [[0.1, 0.1, 0.02]])  # std / max(|mean|, floor)
    assert np.isfinite(cv).all()
    # members that agree on Q = 0 exactly: c_v 0, confident
    agree = np.zeros((4, 1, 2))
    cv0, _ = coefficient_of_variation(agree)
    assert (cv0 == 0).all()
    d = confident_actions(q, None, 0.2, A_SAFE, cv_mean_floor=0.001)
    assert d.action[0] == 2 and d.cv[0, 0] == pytest.approx(1.0)  # tighter floor: rejected
    with pytest.raises(ValueError, match="positive"):
        coefficient_of_variation(q, cv_mean_floor=0.0)


def test_agent_reports_fallback_and_cv_per_episode(monkeypatch):
    torch = pytest.importorskip("torch")
    from tram.agents.ensemble.agent import RPFAgent
    from tram.agents.ensemble.config import split

    dqn, rpf, _ = split({"members": 4})
    net = torch.nn.Linear(1, 1)  # replaced: member_q is fed hand-built Q below
    net.ego_dim, net.car_features, net.n_cars, net.n_actions = 1, 1, 0, 3
    agent = RPFAgent(net, dqn, rpf, c_v_safe=0.2)
    qs = iter(
        [
            ensemble([[0.9, 0.5, 0.5], [0.9, 0.5, 0.5]], [[0.09, 0, 0], [0.45, 0.4, 0.4]]),
            ensemble([[0.9, 0.5, 0.5], [0.9, 0.5, 0.5]], [[0.27, 0.15, 0], [0.09, 0, 0]]),
            ensemble([[0.9, 0.5, 0.5], [0.9, 0.5, 0.5]], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        ]
    )
    monkeypatch.setattr(agent, "member_q", lambda obs: next(qs))
    obs = np.zeros((2, 1), np.float32)
    agent.reset(np.ones(2, bool), obs, {})
    assert agent.act(obs, {}).tolist() == [0, A_SAFE - 3]  # a_safe = the network's n_actions
    assert agent.act(obs, {}).tolist() == [2, 0]  # env 0: c_v 0.3, 0.3 rejected -> action 2
    v = agent.episode_values(np.array([True, True]), {})
    np.testing.assert_allclose(v["fallback_used"], [0.0, 1.0])
    np.testing.assert_allclose(v["cv_mean"], [0.05, (0.5 + 0.1) / 2])  # a_safe: least c_v 0.5
    np.testing.assert_allclose(v["cv_max"], [0.1, 0.5])
    agent.reset(np.array([True, False]), obs, {})  # env 0 starts a new episode, env 1 goes on
    agent.act(obs, {})
    v = agent.episode_values(np.array([True, True]), {})
    np.testing.assert_allclose(v["fallback_used"], [0.0, 1.0])
    np.testing.assert_allclose(v["cv_mean"], [0.0, 0.6 / 3])
    np.testing.assert_allclose(v["cv_max"], [0.0, 0.5])
