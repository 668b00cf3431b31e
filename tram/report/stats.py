"""Interval estimates: every reported rate carries its uncertainty."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (Wilson 1927).

    Unlike the normal approximation it stays inside [0, 1] and is sensible at 0 or n
    successes, which matters for rare outcomes such as collisions. At 0 (n) successes the
    lower (upper) bound is exactly 0 (1): `centre - half` is 0 only up to rounding, and a
    bound a hair above the estimate made negative error bars in the figures.
    """
    if n <= 0:
        return (math.nan, math.nan)
    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


def seed_spread(values: list[float] | np.ndarray) -> float:
    """Sample standard deviation over seeds (NaN with fewer than two seeds)."""
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
    return float(v.std(ddof=1)) if v.size >= 2 else math.nan


def mean_and_spread(values: list[float]) -> tuple[float, float]:
    """(mean over seeds, `seed_spread`) of the values that are not NaN; (NaN, NaN) for none."""
    v = [x for x in values if not math.isnan(x)]
    if not v:
        return math.nan, math.nan
    return float(np.mean(v)), seed_spread(v)
