"""The numba kernel's vectorisable helpers equal what they replace: the half split of
Algorithm 3 (a stable argsort), exp, and the AS241 normal quantile with its tail gathered."""

from __future__ import annotations

import numpy as np
import pytest

kn = pytest.importorskip("tram.belief.kernel_numba")


@pytest.mark.parametrize("M, levels", [(100, None), (100, 7), (31, 3), (2, 1), (9, None)])
@pytest.mark.parametrize("share", [0.5, 0.125, 0.0, 1.0])  # prior_yield
def test_upper_half_is_the_stable_argsort_split(M, levels, share):
    """The h = n_take_way lowest ranks take way, the rest yield; h = M // 2 at an even prior."""
    h = M - int(M * share + 0.5)
    if share == 0.5:
        assert h == M // 2
    rng = np.random.default_rng(M)
    for _ in range(20):
        u = (
            rng.random(M) if levels is None else rng.integers(0, levels, M) / levels
        )  # ties when levels
        order = np.argsort(u, kind="stable")
        expect = np.empty(M, bool)
        expect[order] = np.arange(M) >= h
        out = np.empty(M, bool)
        kn._upper_half(u, h, np.empty(M), out)
        np.testing.assert_array_equal(out, expect)
        assert out.sum() == M - h


def test_exp_many_is_exp_to_rounding():
    x = -np.concatenate(
        [np.random.default_rng(0).exponential(40.0, 20_000), [0.0, 5e-324, 1e-12, 707.9]]
    )
    out = np.empty_like(x)
    kn._exp_many(x, out, np.empty(x.size, np.int64))
    # 2 ulp when compiled on its own; when the fastmath update kernel compiled it first (a fresh
    # numba cache, as in CI) LLVM's fast exp is within ~1e-14 relative: the kernel's contract.
    np.testing.assert_allclose(out, np.exp(x), rtol=1e-13, atol=0)
    low = np.array([-708.5, -745.0, -1e4, -np.inf])
    out = np.empty_like(low)
    kn._exp_many(low, out, np.empty(low.size, np.int64))
    assert (out == 0.0).all()


def test_icdf_many_is_the_scalar_quantile_bit_for_bit():
    rng = np.random.default_rng(1)
    u = np.concatenate([rng.random(5000), [1e-300, 0.5, 0.075, 0.925, 0.07499999, 1 - 1e-16]])
    z = np.empty_like(u)
    kn._icdf_many(u, z, np.empty(u.size, np.int64))
    assert z.tolist() == [kn._icdf(x) for x in u]
    assert (np.abs(u - 0.5) > 0.425).sum() > 500  # the tail branch ran
