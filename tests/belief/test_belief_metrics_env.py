"""Intention scoring and the belief vector environment used to train QID / QPF."""

from __future__ import annotations

import numpy as np
import pytest

from tram.agents.paper_d.belief_env import BeliefVecEnv
from tram.belief import FilterParams
from tram.belief.metrics import IntentionScorer, score_intentions
from tram.belief.observations import estimate_observation, intention_features


def test_scores_known_values():
    b, ll = score_intentions(np.array([[0.9, 0.2, np.nan]]), np.array([[1, 1, -1]]))
    np.testing.assert_allclose(b[0, :2], [0.01, 0.64])
    np.testing.assert_allclose(ll[0, :2], [-np.log(0.9), -np.log(0.2)])
    assert np.isnan(b[0, 2]) and np.isnan(ll[0, 2])


def test_scorer_bins_by_seconds_since_first_seen():
    sc = IntentionScorer(dt_decision=2.0)
    sc.add(np.array([[0.5, 0.5]]), np.array([[1, 0]]), np.array([[0, 0]]))
    sc.add(np.array([[1.0, 0.0]]), np.array([[1, 0]]), np.array([[1, 1]]))
    rows = {(t, n): v for t, n, v in sc.rows()}
    assert rows[(0, "intention_brier")] == pytest.approx(0.25)
    assert rows[(2, "intention_brier")] == pytest.approx(0.0)
    assert rows[(2, "intention_accuracy")] == 1.0 and rows[(0, "intention_count")] == 2


def test_intention_features_threshold():
    p = np.array([[0.6, 0.4, np.nan]])
    np.testing.assert_array_equal(intention_features(p, 0.5)[0], [[0, 1], [1, 0], [-1, -1]])
    np.testing.assert_array_equal(intention_features(p, 0.8)[0, :2], [[1, 0], [1, 0]])
    np.testing.assert_allclose(intention_features(p)[0, :2], [[0.4, 0.6], [0.6, 0.4]])
    obs = estimate_observation(np.zeros((1, 4)), np.array([[[10, 5], [20, 4], [-1, -1]]]), p, 0.5)
    np.testing.assert_array_equal(obs[0, 4:], [10, 5, 0, 1, 20, 4, 1, 0, -1, -1, -1, -1])


@pytest.mark.parametrize("mode", ["qid", "qpf"])
def test_belief_env_shapes_and_autoreset(mode):
    fp = FilterParams(n_particles=16, resample_threshold=12)
    env = BeliefVecEnv(None, 8, seed=0, mode=mode, filter_params=fp)
    obs, info = env.reset()
    assert obs.shape == (8, env.layout.dim) and obs.dtype == np.float32
    seen_done = False
    for _ in range(30):
        obs, r, term, trunc, info = env.step(np.zeros(8, np.int64))
        assert obs.shape == info["final_obs"].shape == (8, env.layout.dim)
        assert np.isfinite(obs).all() and np.isfinite(info["final_obs"]).all()
        done = term | trunc
        if done.any():
            seen_done = True
            # the final belief belongs to the finished episode, the obs to the new one
            assert not np.array_equal(obs[done], info["final_obs"][done])
            if mode == "qid":  # a new episode's cars all start at 50/50
                z = obs[done][:, 4:].reshape(-1, 4, 4)
                present = z[..., 0] != -1
                np.testing.assert_allclose(z[..., 3][present], 0.5, atol=1e-6)
        if mode == "qpf":
            w = obs[:, -fp.n_particles :]
            np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-5)
    assert seen_done


def test_belief_env_episode_does_not_depend_on_num_envs():
    """Episode 0 runs in slot 0 of both envs with the same actions: same belief observations."""
    fp = {"n_particles": 20, "resample_threshold": 15}
    envs = [BeliefVecEnv(None, n, seed=3, mode="qid", filter_params=fp) for n in (1, 5)]
    obs = [env.reset()[0] for env in envs]
    for _ in range(30):
        np.testing.assert_array_equal(obs[0][0], obs[1][0])
        steps = [env.step(np.zeros(env.num_envs, np.int64)) for env in envs]
        if steps[0][2][0] or steps[0][3][0]:
            np.testing.assert_array_equal(steps[0][4]["final_obs"][0], steps[1][4]["final_obs"][0])
            break
        obs = [s[0] for s in steps]
