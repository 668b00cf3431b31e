"""The belief layer's smaller rules against values worked out by hand: parameter validation,
an empty / cleared belief, intention scores, id reconstruction for final observations, the QPF
scaler and network options, and odd particle counts in Algorithm 3."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig
from tram.agents.paper_d.belief_env import _FRESH_ID, BeliefVecEnv, reconstruct_ids
from tram.agents.paper_d.qpf_network import ParticleScaler, build_particle_network
from tram.belief import FilterParams, ParticleFilter
from tram.belief.metrics import LOG_EPS, IntentionScorer, score_intentions
from tram.belief.particle_filter import BeliefState, _resolve_backend, draw_noise
from tram.sim import rng as crng

EGO_FAR = np.array([[60.0, 50.0, 5.0, 0.0]])
EC = {"yield_release": "ego_cleared"}  # a simulator rule the filter models


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"n_particles": 1}, r"n_particles must be >= 2"),
        ({"resample_threshold": 101.0}, r"resample_threshold must be in \[0, n_particles\]"),
        ({"resample_threshold": -1.0}, r"resample_threshold must be in \[0, n_particles\]"),
        ({"xi": 1.5}, r"xi must be in \[0, 1\]"),
        ({"xi": -0.1}, r"xi must be in \[0, 1\]"),
        ({"sigma_a": -0.1}, r"sigma_a must be >= 0 and sigma_p, sigma_v > 0"),
        ({"sigma_p": 0.0}, r"sigma_a must be >= 0 and sigma_p, sigma_v > 0"),
        ({"sigma_v": 0.0}, r"sigma_a must be >= 0 and sigma_p, sigma_v > 0"),
        ({"dt_physics": 0.3}, r"dt_decision must be a positive integer multiple"),
        ({"car_params": "x"}, r"car_params must be one of \('sampled', 'nominal'\), got 'x'"),
        (
            {"yield_release": "x"},
            r"yield_release must be one of \('ego_cleared', 'never'\), got 'x'",
        ),
        ({"backend": "gpu"}, r"backend must be one of \('auto', 'numpy', 'numba'\), got 'gpu'"),
        ({"v_desired_min": 0.0}, r"need 0 < v_desired_min <= v_desired_max"),
        ({"v_desired_min": 8.0}, r"need 0 < v_desired_min <= v_desired_max"),
        ({"alpha_b_min": 0.0}, r"need 0 < alpha_b_min <= alpha_b_max"),
        ({"alpha_b_min": 5.0}, r"need 0 < alpha_b_min <= alpha_b_max"),
    ],
)
def test_invalid_filter_params_are_refused(overrides, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        FilterParams(**overrides)


def test_boundary_filter_params_are_accepted():
    for kw in (
        {"n_particles": 2, "resample_threshold": 2.0},
        {"resample_threshold": 0.0},
        {"xi": 0.0},
        {"xi": 1.0},
        {"sigma_a": 0.0},
        {"v_desired_min": 7.0, "alpha_b_min": 4.0},
    ):
        prm = FilterParams(**kw)
        assert all(getattr(prm, k) == v for k, v in kw.items())
    assert FilterParams().v_desired_nominal == 4.5 and FilterParams().alpha_b_nominal == 2.25
    assert FilterParams().zone_exit == -7.5 and FilterParams().n_substeps == 8


def test_filter_backend_rule():
    assert _resolve_backend("auto", 3.0) == "numpy"  # the kernel implements delta = 4 only
    assert _resolve_backend("numpy", 4.0) == "numpy"
    pytest.importorskip("numba")
    assert _resolve_backend("auto", 4.0) == "numba" == _resolve_backend("numba", 3.0)
    assert ParticleFilter(FilterParams(delta=3.0)).backend == "numpy"


def test_empty_and_cleared_belief_are_uniform_and_trackless():
    s = BeliefState.empty(2, 5, 3)
    assert s.ids.dtype == np.int64 and (s.ids == -1).all() and not s.present.any()
    np.testing.assert_allclose(np.exp(s.logw), 0.2)
    assert (s.ess == 5.0).all() and not s.resampled.any()
    s.ids[:] = 4
    s.p[:] = 3.0
    s.yld[:] = True
    s.logw[:] = np.log([0.5, 0.2, 0.1, 0.1, 0.1])
    s.ess[:] = 2.0
    s.resampled[:] = True
    s.clear(np.array([True, False]))
    assert (s.ids[0] == -1).all() and (s.ids[1] == 4).all()
    assert not s.yld[0].any() and s.yld[1].all() and (s.p[0] == 0.0).all()
    np.testing.assert_allclose(np.exp(s.logw[0]), 0.2)
    assert s.ess.tolist() == [5.0, 2.0] and s.resampled.tolist() == [False, True]
    pf = ParticleFilter(FilterParams(n_particles=5, resample_threshold=4.0), 1, 3)
    assert pf.steps.dtype == np.int64 and (pf.steps == 0).all()


def test_intention_scores_by_hand():
    p = np.array([[0.8, 0.3, np.nan, 0.5]])
    y = np.array([[1, 0, 1, -1]])
    brier, ll = score_intentions(p, y)
    np.testing.assert_allclose(brier[0, :2], [0.04, 0.09])
    np.testing.assert_allclose(ll[0, :2], [-math.log(0.8), -math.log(0.7)])
    assert np.isnan(brier[0, 2:]).all() and np.isnan(ll[0, 2:]).all()
    _, ll = score_intentions(np.array([[0.0, 1.0]]), np.array([[1, 0]]))  # clipped, finite
    np.testing.assert_allclose(ll[0], -math.log(LOG_EPS), rtol=1e-6)


def test_intention_scorer_bins_and_sums_by_hand():
    sc = IntentionScorer(dt_decision=2.0, max_age=3)
    assert sc.summary()["intention_count"] == 0.0 and math.isnan(sc.summary()["intention_brier"])
    sc.add(np.array([[0.8, 0.3]]), np.array([[1, 0]]), np.array([[0, 5]]))  # age 5 -> bin 3
    sc.add(np.array([[0.4, 0.9]]), np.array([[1, -1]]), np.array([[0, 1]]))
    rows = {(t, name): v for t, name, v in sc.rows()}
    assert rows[0, "intention_count"] == 2.0 and rows[6, "intention_count"] == 1.0
    assert rows[0, "intention_brier"] == pytest.approx((0.04 + 0.36) / 2)
    assert rows[0, "intention_accuracy"] == 0.5  # 0.8 right, 0.4 wrong
    assert rows[6, "intention_logloss"] == pytest.approx(-math.log(0.7))
    assert rows[6, "intention_accuracy"] == 1.0
    summary = sc.summary()
    assert summary == pytest.approx(
        {
            "intention_brier": (0.04 + 0.09 + 0.36) / 3,
            "intention_count": 3.0,
            "intention_logloss": -(math.log(0.8) + math.log(0.7) + math.log(0.4)) / 3,
            "intention_accuracy": 2 / 3,
        }
    )
    assert IntentionScorer().dt == 2.0 and IntentionScorer().max_age == 64
    sc.reset()
    assert sc.summary()["intention_count"] == 0.0


def test_reconstruct_ids_matches_predicted_means_within_the_gate():
    pf = ParticleFilter(FilterParams(n_particles=2, resample_threshold=1.5), 1, 3)
    s = pf.state
    s.ids[0] = [10, 11, -1]
    s.logw[0] = np.log([0.25, 0.75])
    s.p[0, :, 0], s.v[0, :, 0] = [20.0, 24.0], [2.0, 2.0]  # mean 23, predicted 23 - 2 * 2 = 19
    s.p[0, :, 1], s.v[0, :, 1] = [40.0, 40.0], [0.0, 0.0]  # predicted 40
    cars = np.array([[[41.0, 0.0], [18.0, 2.0], [70.0, 3.0]]])
    ids = reconstruct_ids(pf, cars, np.array([[True, True, True]]), dt=2.0, gate=1.5)
    assert ids[0].tolist() == [11, 10, _FRESH_ID]  # 70 m is far from every track
    ids = reconstruct_ids(pf, cars, np.array([[True, False, True]]), dt=2.0, gate=0.5)
    assert ids[0].tolist() == [_FRESH_ID, -1, _FRESH_ID + 1]  # gate too tight: fresh ids
    # a track is used once: two cars next to track 11 -> the second gets a fresh id
    ids = reconstruct_ids(
        pf,
        np.array([[[40.2, 0.0], [39.9, 0.0], [-1, -1]]]),
        np.array([[True, True, False]]),
        dt=2.0,
        gate=1.5,
    )
    assert ids[0].tolist() == [11, _FRESH_ID, -1]


def test_final_belief_keeps_absent_slots_absent():
    # one car, two observation slots: slot 1 is absent (-1, -1) in every observation, and the
    # final belief (ids reconstructed by position) must leave it absent too
    env = BeliefVecEnv(
        {**EC, "n_cars": 1, "n_obs_cars": 2, "time_limit": 2.0},
        num_envs=2,
        seed=3,
        mode="qid",
        filter_params={"n_particles": 8, "resample_threshold": 6.0},
    )
    assert env.filter.seed == 3 and BeliefVecEnv({**EC, "n_cars": 1}).filter.seed == 0
    env.reset()
    _, _, _, trunc, info = env.step(np.ones(2, np.int64))  # 2 s limit: every episode ends
    assert trunc.all()
    final = info["final_obs"].reshape(2, -1)[:, 4:].reshape(2, 2, 4)
    assert (final[:, 1] == -1.0).all()  # absent slot: p, v, zeta_tw, zeta_yd all -1
    assert (final[:, 0, 0] > 0).all() and np.allclose(final[:, 0, 2] + final[:, 0, 3], 1.0)


def test_qpf_scaler_scales_each_particle_and_keeps_weights():
    env = BeliefVecEnv(
        {**EC, "n_cars": 1, "n_obs_cars": 1, "p_lim": 40.0},
        num_envs=1,
        mode="qpf",
        filter_params={"n_particles": 2, "resample_threshold": 1.5},
    )
    sc = env.make_scaler(None, normalize=True)
    assert sc.inner.car_scale == (40.0, 7.0, 1.0, 1.0) and sc.n_particles == 2
    raw = env.make_scaler(None, normalize=False)
    assert raw.inner.ego_scale == (1.0,) * 4 and raw.inner.car_scale == (1.0,) * 4
    obs = np.array(
        [93.5, 40.0, 2.5, 5.0, 20.0, 3.5, 0.0, 1.0, -1.0, -1.0, -1.0, -1.0, 0.75, 0.25], np.float32
    )
    x = sc(obs)  # one belief without a batch axis
    expect = [1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0, 1.0, -1, -1, -1, -1, 0.75, 0.25]
    np.testing.assert_allclose(x, expect, rtol=1e-6)
    assert x.dtype == np.float32
    np.testing.assert_array_equal(sc(obs[None, None])[0, 0], x)
    assert ParticleScaler.from_dict(sc.to_dict()) == sc
    assert env.make_network(DQNConfig(), 2) is not None
    assert BeliefVecEnv({**EC, "n_cars": 1}, mode="qid").make_scaler(None, True) is None


def test_qpf_network_options_reach_the_network():
    torch.manual_seed(0)
    duel = build_particle_network(DQNConfig(dueling=True), 4, 4, 2, 2, 3)
    assert duel.head.value is not None
    drop = build_particle_network(DQNConfig(dropout=0.5), 4, 4, 2, 2, 3)
    x = torch.randn(16, 4 + 3 * (2 * 4 + 1))
    drop.train()
    q = drop(x)
    assert q.std(0).min() > 0  # p = 0.5 keeps half the units: Q still depends on the input
    drop.eval()
    torch.testing.assert_close(drop(x), drop(x))


@pytest.mark.parametrize("backend", ["auto", "numpy"])
@pytest.mark.parametrize("M", [9, 2])
def test_odd_particle_counts_start_with_the_extra_particle_yielding(backend, M):
    prm = FilterParams(n_particles=M, resample_threshold=0.0, backend=backend)
    pf = ParticleFilter(prm, 1, 1, seed=2)
    s = pf.update(np.array([[[20.0, 3.0]]]), np.array([[5]]), np.array([[True]]), EGO_FAR)
    assert int(s.yld[0, :, 0].sum()) == M - M // 2


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_nominal_car_params_give_every_particle_the_middle_of_the_range(backend):
    prm = FilterParams(n_particles=4, resample_threshold=3.0, car_params="nominal", backend=backend)
    pf = ParticleFilter(prm, 1, 1)
    s = pf.update(np.array([[[20.0, 3.0]]]), np.array([[5]]), np.array([[True]]), EGO_FAR)
    np.testing.assert_allclose(s.inv_vdes[0, :, 0], 1.0 / 4.5)
    np.testing.assert_allclose(s.k_ab[0, :, 0], 1.0 / (2.0 * math.sqrt(0.73 * 2.25)))


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_yield_release_never_keeps_yielders_yielding_after_ego_cleared(backend):
    # a standing yielding particle at 20 m: released (ego cleared) it drives off, else it stays
    out = {}
    for release in ("never", "ego_cleared"):
        prm = FilterParams(
            n_particles=2,
            xi=0.0,
            sigma_a=0.0,
            resample_threshold=0.0,
            yield_release=release,
            backend=backend,
        )
        pf = ParticleFilter(prm, 1, 1)
        s = pf.state
        s.ids[0, 0], s.p[0, :, 0], s.v[0], s.yld[0] = 5, 20.0, 0.0, True
        s.inv_vdes[0], s.k_ab[0], s.ego_cleared[0] = 0.2, 0.3, True
        cleared = np.array([[0.0, -10.0, 5.0, 0.0]])  # ego p_int -10 < -7.5
        out[release] = pf.update(
            np.array([[[20.0, 0.0]]]), np.array([[5]]), np.array([[True]]), cleared
        ).v[0, :, 0]
    np.testing.assert_array_equal(out["never"], 0.0)
    assert (out["ego_cleared"] > 0.5).all()


def test_draw_noise_takes_keys_as_any_integer_array():
    keys = [int(k) for k in crng.episode_key(1, np.arange(2))]
    steps, present, new = np.array([0, 3]), np.ones((2, 2), bool), np.zeros((2, 2), bool)
    a = draw_noise(np.array(keys, np.uint64), steps, present, new, 4)
    b = draw_noise(keys, steps.tolist(), present.tolist(), new, 4)
    np.testing.assert_array_equal(a.flip_u, b.flip_u)
    np.testing.assert_array_equal(a.accel, b.accel)
    np.testing.assert_array_equal(a.resample_u, b.resample_u)


@pytest.mark.parametrize("backend", ["auto", "numpy"])
@pytest.mark.parametrize("p_yield, yielders", [(0.125, 13), (0.5, 50), (0.0, 0), (1.0, 100)])
def test_a_new_cars_particles_start_at_the_scenarios_share_of_yielders(backend, p_yield, yielders):
    """Alg. 3 starts a car at 50/50 for an even mix; the filter's prior is the scenario's
    p_yield (12.5 of 100 particles round to 13 yielding: halves go to yield)."""
    from tram.sim.paper_d.params import IntersectionParams

    env = IntersectionParams(p_yield=p_yield)
    prm = FilterParams.from_env(env, resample_threshold=0.0, backend=backend)
    assert prm.prior_yield == p_yield and prm.n_take_way == 100 - yielders
    pf = ParticleFilter(prm, 1, 1, seed=2)
    s = pf.update(np.array([[[20.0, 3.0]]]), np.array([[5]]), np.array([[True]]), EGO_FAR)
    assert int(s.yld[0, :, 0].sum()) == yielders
    assert FilterParams.from_env(None).prior_yield == 0.5  # Algorithm 3 without a scenario
    with pytest.raises(ValueError, match="prior_yield must be in"):
        FilterParams(prior_yield=1.5)
