import numpy as np
import pytest

from tram.sim import IntersectionParams, Outcome, rng
from tram.sim.paper_d import streams as d_streams


def test_counter_rng_vector_matches_scalar_bits():
    keys = rng.episode_key(7, np.arange(5))
    for e in range(5):
        k = rng.episode_key_scalar(7, e)
        assert int(keys[e]) == k
        for a, b in [(0, 0), (3, 1), (2**20, 12345)]:
            assert int(rng.bits(keys[e : e + 1], d_streams.T_V0, a, b)[0]) == rng.bits_scalar(
                k, d_streams.T_V0, a, b
            )
            assert rng.uniform(keys[e : e + 1], d_streams.T_V0, a, b)[0] == rng.uniform_scalar(
                k, d_streams.T_V0, a, b
            )
            z = rng.normal_pair(keys[e : e + 1], d_streams.T_NOISE, a, b)
            zs = rng.normal_pair_scalar(k, d_streams.T_NOISE, a, b)
            np.testing.assert_allclose([z[0][0], z[1][0]], zs, rtol=1e-12, atol=1e-14)


def test_counter_rng_distribution():
    key = rng.episode_key(1, np.arange(20000))
    u = rng.uniform(key, d_streams.T_V0, 0, 0)
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01
    z1, z2 = rng.normal_pair(key, d_streams.T_NOISE, 3, 1)
    for z in (z1, z2):
        assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.03
    assert abs(np.corrcoef(z1, z2)[0, 1]) < 0.03
    # different coordinates give different streams
    assert not np.array_equal(u, rng.uniform(key, d_streams.T_V0, 0, 1))
    assert not np.array_equal(
        u, rng.uniform(rng.episode_key(2, np.arange(20000)), d_streams.T_V0, 0, 0)
    )


def test_params_defaults_follow_table2():
    p = IntersectionParams()
    assert (p.dt_decision, p.p_lim, p.T_gap, p.T_stop) == (2.0, 50.0, 1.5, 10.0)
    assert (p.v0_min, p.v0_max, p.v_desired_min, p.v_desired_max) == (2.0, 7.0, 2.0, 7.0)
    assert (p.ego_v0, p.ego_v_desired, p.sigma_p, p.sigma_v, p.n_obs_cars) == (
        5.0,
        5.0,
        2.0,
        1.0,
        4,
    )
    assert (p.a_max, p.alpha_b_min, p.alpha_b_max, p.delta, p.d0, p.car_length) == (
        0.73,
        0.5,
        4.0,
        4.0,
        2.0,
        4.0,
    )
    assert (p.r_goal, p.r_collision, p.r_safe_stop, p.r_deadlock, p.r_step) == (
        8.0,
        -10.0,
        0.4,
        -0.6,
        -0.01,
    )
    assert p.n_substeps == 8 and p.stop_substeps == 40


def test_params_from_dict_roundtrip_and_rejects_unknown():
    p = IntersectionParams.from_dict({"n_cars": 2, "overtake": True})
    assert p.n_cars == 2 and p.overtake
    assert IntersectionParams.from_dict(p.to_dict()) == p
    with pytest.raises(ValueError) as err:
        IntersectionParams.from_dict({"n_carz": 2})
    assert "n_carz" in str(err.value) and "n_cars" in str(err.value) and "p_lim" in str(err.value)
    with pytest.raises(ValueError):
        IntersectionParams(n_cars=5)  # more cars than observed slots
    with pytest.raises(ValueError):
        IntersectionParams(dt_physics=0.3)  # not a divisor of dt_decision
    with pytest.raises(Exception):
        p.n_cars = 3  # frozen


def test_outcome_codes():
    assert [int(o) for o in Outcome] == [0, 1, 2, 3, 4, 5]
    assert (
        Outcome.SAFE_STOP.label == "safe_stop"
        and Outcome.from_label("deadlock") is Outcome.DEADLOCK
    )
