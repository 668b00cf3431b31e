import math

import pytest

from tram.report.stats import seed_spread, wilson_interval


@pytest.mark.parametrize(
    "k, n, lo, hi",
    [
        # Reference values computed by hand from Wilson (1927) with z = 1.959964.
        (0, 10, 0.0, 0.27753),
        (5, 10, 0.23659, 0.76341),
        (10, 10, 0.72247, 1.0),
        (21, 2000, 0.006878, 0.015999),
        (1690, 2000, 0.82848, 0.86020),
    ],
)
def test_wilson_reference_values(k, n, lo, hi):
    a, b = wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=2e-5)
    assert b == pytest.approx(hi, abs=2e-5)


def test_wilson_contains_point_and_shrinks():
    a1, b1 = wilson_interval(30, 100)
    a2, b2 = wilson_interval(300, 1000)
    assert a1 < 0.3 < b1 and a2 < 0.3 < b2
    assert (b2 - a2) < (b1 - a1)


def test_wilson_empty():
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_seed_spread():
    assert seed_spread([0.1, 0.3]) == pytest.approx(0.141421, abs=1e-6)
    assert math.isnan(seed_spread([0.5]))


@pytest.mark.parametrize("n", [3, 6, 10, 13, 2000])
def test_wilson_is_exact_at_zero_and_n_successes(n):
    # These n gave a lower bound a rounding error above 0 (or an upper one below 1).
    assert wilson_interval(0, n)[0] == 0.0
    assert wilson_interval(n, n)[1] == 1.0
