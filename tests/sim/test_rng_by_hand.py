"""The counter RNG's 32-bit halves and normal quantiles against values computed independently:
the bits split by hand and the normal quantile of Python's statistics module (AS241 is exact to
about 1e-16, so 1e-12 relative is a safe margin)."""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pytest

from tram.belief import streams as pf_streams
from tram.sim import rng
from tram.sim.paper_d import streams as d_streams

KEY = rng.episode_key_scalar(11, 3)
COORDS = [
    (pf_streams.T_PF_FLIP, 0, 0),
    (pf_streams.T_PF_ACCEL, 2, 5),
    (pf_streams.T_PF_INIT_PV, 7, 2**20 + 3),
]
# central branch |u - 1/2| <= 0.425, both tails, the tails' extremes and the branch edges
U = [2.0**-33, 1e-9, 1e-4, 0.02, 0.074, 0.0751, 0.3, 0.5, 0.61, 0.9249, 0.926, 0.99, 1 - 2.0**-33]


@pytest.mark.parametrize("u", U)
def test_normal_quantile_is_the_normal_inverse_cdf(u):
    expect = NormalDist().inv_cdf(u)
    assert rng.normal_icdf_scalar(u) == pytest.approx(expect, rel=1e-12, abs=1e-15)
    assert rng.normal_icdf(np.array([u]))[0] == pytest.approx(expect, rel=1e-12, abs=1e-15)


def test_normal_quantile_vector_mixes_branches_in_place():
    u = np.array(U)
    np.testing.assert_allclose(
        rng.normal_icdf(u), [NormalDist().inv_cdf(x) for x in U], rtol=1e-12, atol=1e-15
    )
    assert rng.normal_icdf([0.5]).tolist() == [0.0]  # lists are accepted


@pytest.mark.parametrize("tag, a, b", COORDS)
def test_uniform32_pair_is_the_two_halves_of_one_hash(tag, a, b):
    h = rng.bits_scalar(KEY, tag, a, b)
    hi, lo = (h >> 32) / 2.0**32, (h & 0xFFFFFFFF) / 2.0**32
    assert rng.uniform32_pair_scalar(KEY, tag, a, b) == (hi, lo)
    v_hi, v_lo = rng.uniform32_pair(np.array([KEY], np.uint64), tag, a, b)
    assert (v_hi[0], v_lo[0]) == (hi, lo)
    assert 0.0 <= hi < 1.0 and 0.0 <= lo < 1.0 and hi != lo


@pytest.mark.parametrize("tag, a, b", COORDS)
def test_normal_pair_icdf_inverts_the_centred_halves(tag, a, b):
    h = rng.bits_scalar(KEY, tag, a, b)
    u1, u2 = ((h >> 32) + 0.5) / 2.0**32, ((h & 0xFFFFFFFF) + 0.5) / 2.0**32
    expect = (NormalDist().inv_cdf(u1), NormalDist().inv_cdf(u2))
    z = rng.normal_pair_icdf_scalar(KEY, tag, a, b)
    assert z == pytest.approx(expect, rel=1e-12, abs=1e-15)
    zv = rng.normal_pair_icdf(np.array([KEY], np.uint64), tag, a, b)
    assert (zv[0][0], zv[1][0]) == pytest.approx(expect, rel=1e-12, abs=1e-15)


def test_normal_pair_is_box_muller_of_the_two_halves():
    tag, a, b = d_streams.T_NOISE, 4, 1
    h = rng.bits_scalar(KEY, tag, a, b)
    u1, u2 = ((h >> 32) + 1) / 2.0**32, (h & 0xFFFFFFFF) / 2.0**32
    r = np.sqrt(-2.0 * np.log(u1))
    expect = (r * np.cos(2 * np.pi * u2), r * np.sin(2 * np.pi * u2))
    z = rng.normal_pair(np.array([KEY], np.uint64), tag, a, b)
    assert (z[0][0], z[1][0]) == pytest.approx(expect, rel=1e-12)
    assert rng.normal_pair_scalar(KEY, tag, a, b) == pytest.approx(expect, rel=1e-12)
