"""Counter-based random numbers: every variate is a pure function of its coordinates.

A variate is ``hash(seed, episode, tag, a, b)`` with a splitmix64 finaliser, so any episode
can be regenerated from (run seed, episode index) alone, whatever the batch size or the slot
that ran it, and a whole batch is drawn with a handful of vectorised uint64 operations.

Coordinates: ``tag`` names the stream (a quantity of one paper: the tags are reserved per
plug-in, see TAG_BITS); ``a`` and ``b`` are 24 and 32 bits that the paper's stream module
documents (Paper D: car slot and spawn generation for car quantities, decision step and car
slot for observation noise). The numpy functions take arrays, the ``*_scalar`` twins take
Python ints and are used by the reference implementations; both give bit-identical bits (and
identical uniforms).
"""

from __future__ import annotations

import math

import numpy as np

MASK64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
M1 = 0xBF58476D1CE4E5B9
M2 = 0x94D049BB133111EB

#: A tag is 8 bits: 256 streams, in blocks of 16 that the plug-ins claim in their declarations
#: (`Plugin.rng_blocks`, checked unique across plug-ins); each paper names the streams of its
#: blocks with `tram.contract.plugins.rng_tags` in its own module (Paper D's simulator:
#: tram/sim/paper_d/streams.py, its particle filter: tram/belief/streams.py, Paper C:
#: tram/sim/paper_c/streams.py), so no tag is picked by hand and two papers never share one.
TAG_BITS = 8

_U64 = np.uint64
_S30, _S27, _S31, _S32, _S11 = _U64(30), _U64(27), _U64(31), _U64(32), _U64(11)
_M1, _M2, _GOLD = _U64(M1), _U64(M2), _U64(GOLDEN)
_LOW32 = _U64(0xFFFFFFFF)
_TWO_M53 = 2.0**-53
_TWO_M32 = 2.0**-32
_TWO_PI = 2.0 * math.pi

# Wichura's AS241 (PPND16) rational approximation of the normal quantile, coefficients highest
# power first (as CPython's statistics.NormalDist.inv_cdf). Used by the `*_icdf` functions: a
# 32-bit uniform u = (k + 1/2) 2^-32 has min(u, 1 - u) >= 2^-33, so AS241's third branch
# (min(u, 1 - u) < exp(-25)) is never needed. The central branch (85 % of draws) is arithmetic
# only, so numpy, numba and Python give the same bits there.
AS241_A = (
    2.5090809287301226727e3,
    3.3430575583588128105e4,
    6.7265770927008700853e4,
    4.5921953931549871457e4,
    1.3731693765509461125e4,
    1.9715909503065514427e3,
    1.3314166789178437745e2,
    3.3871328727963666080e0,
)
AS241_B = (
    5.2264952788528545610e3,
    2.8729085735721942674e4,
    3.9307895800092710610e4,
    2.1213794301586595867e4,
    5.3941960214247511077e3,
    6.8718700749205790830e2,
    4.2313330701600911252e1,
    1.0,
)
AS241_C = (
    7.74545014278341407640e-4,
    2.27238449892691845833e-2,
    2.41780725177450611770e-1,
    1.27045825245236838258e0,
    3.64784832476320460504e0,
    5.76949722146069140550e0,
    4.63033784615654529590e0,
    1.42343711074968357734e0,
)
AS241_D = (
    1.05075007164441684324e-9,
    5.47593808499534494600e-4,
    1.51986665636164571966e-2,
    1.48103976427480074590e-1,
    6.89767334985100004550e-1,
    1.67638483018380384940e0,
    2.05319162663775882187e0,
    1.0,
)


def _horner(coef, x):
    y = coef[0]
    for c in coef[1:]:
        y = y * x + c
    return y


# --- scalar (pure Python ints) -------------------------------------------------------------
def mix64_scalar(z: int) -> int:
    """splitmix64 finaliser on a Python int (mod 2**64)."""
    z &= MASK64
    z = ((z ^ (z >> 30)) * M1) & MASK64
    z = ((z ^ (z >> 27)) * M2) & MASK64
    return z ^ (z >> 31)


def episode_key_scalar(seed: int, episode: int) -> int:
    return mix64_scalar(mix64_scalar(seed + GOLDEN) ^ (episode & MASK64))


def word_scalar(tag: int, a: int, b: int) -> int:
    return (tag << 56) | (a << 32) | b


def bits_scalar(key: int, tag: int, a: int, b: int) -> int:
    return mix64_scalar(key + word_scalar(tag, a, b) * GOLDEN)


def uniform_scalar(key: int, tag: int, a: int, b: int) -> float:
    """U[0, 1) with 53 random bits."""
    return (bits_scalar(key, tag, a, b) >> 11) * _TWO_M53


def uniform32_pair_scalar(key: int, tag: int, a: int, b: int) -> tuple[float, float]:
    """Two U[0, 1) with 32 random bits each, from the high and low halves of one hash."""
    h = bits_scalar(key, tag, a, b)
    return (h >> 32) * _TWO_M32, (h & 0xFFFFFFFF) * _TWO_M32


def normal_icdf_scalar(u: float) -> float:
    """N(0, 1) quantile of u in [2^-33, 1 - 2^-33] (AS241, see AS241_A)."""
    q = u - 0.5
    if abs(q) <= 0.425:
        r = 0.180625 - q * q
        return q * _horner(AS241_A, r) / _horner(AS241_B, r)
    r = math.sqrt(-math.log(u if q <= 0.0 else 1.0 - u)) - 1.6
    x = _horner(AS241_C, r) / _horner(AS241_D, r)
    return -x if q < 0.0 else x


def normal_pair_icdf_scalar(key: int, tag: int, a: int, b: int) -> tuple[float, float]:
    """Two independent N(0, 1) by inversion (AS241) of the two 32-bit halves of one hash,
    u = (half + 1/2) 2^-32; no sin / cos, and no log for 85 % of the draws."""
    h = bits_scalar(key, tag, a, b)
    return (
        normal_icdf_scalar(((h >> 32) + 0.5) * _TWO_M32),
        normal_icdf_scalar(((h & 0xFFFFFFFF) + 0.5) * _TWO_M32),
    )


def normal_pair_scalar(key: int, tag: int, a: int, b: int) -> tuple[float, float]:
    """Two independent N(0, 1) by Box-Muller from the two 32-bit halves of one hash."""
    h = bits_scalar(key, tag, a, b)
    u1 = ((h >> 32) + 1) * _TWO_M32
    u2 = (h & 0xFFFFFFFF) * _TWO_M32
    r = math.sqrt(-2.0 * math.log(u1))
    th = _TWO_PI * u2
    return r * math.cos(th), r * math.sin(th)


# --- vectorised (numpy uint64) ---------------------------------------------------------------
def mix64(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser, elementwise on uint64 arrays (wrap-around arithmetic)."""
    z = z ^ (z >> _S30)
    z = z * _M1
    z = z ^ (z >> _S27)
    z = z * _M2
    return z ^ (z >> _S31)


def episode_key(seed: int, episode: np.ndarray) -> np.ndarray:
    """Per-episode key, uint64 array shaped like `episode`."""
    s = _U64(mix64_scalar(seed + GOLDEN))
    return mix64(s ^ np.asarray(episode).astype(np.uint64))


def word(tag: int, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
    a = np.asarray(a).astype(np.uint64)
    b = np.asarray(b).astype(np.uint64)
    return (_U64(tag) << _U64(56)) | (a << _S32) | b


def bits(key: np.ndarray, tag: int, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
    w = np.atleast_1d(word(tag, a, b))  # 0-d uint64 products would warn on wrap-around
    return mix64(key + w * _GOLD)


def uniform(key: np.ndarray, tag: int, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
    """U[0, 1), broadcasting key, a and b."""
    return (bits(key, tag, a, b) >> _S11).astype(np.float64) * _TWO_M53


def uniform32_pair(key: np.ndarray, tag: int, a: np.ndarray | int, b: np.ndarray | int):
    """Two U[0, 1) arrays with 32 random bits each (high and low halves of one hash)."""
    h = bits(key, tag, a, b)
    return (h >> _S32).astype(np.float64) * _TWO_M32, (h & _LOW32).astype(np.float64) * _TWO_M32


def normal_pair(key: np.ndarray, tag: int, a: np.ndarray | int, b: np.ndarray | int):
    """Two independent N(0, 1) arrays, broadcasting key, a and b (Box-Muller, one hash per pair)."""
    h = bits(key, tag, a, b)
    u1 = ((h >> _S32).astype(np.float64) + 1.0) * _TWO_M32
    u2 = (h & _LOW32).astype(np.float64) * _TWO_M32
    r = np.sqrt(-2.0 * np.log(u1))
    th = _TWO_PI * u2
    return r * np.cos(th), r * np.sin(th)


def normal_icdf(u: np.ndarray) -> np.ndarray:
    """N(0, 1) quantile of u in [2^-33, 1 - 2^-33], elementwise (AS241, see AS241_A)."""
    u = np.asarray(u, np.float64)
    q = u - 0.5
    r = 0.180625 - q * q
    x = q * _horner(AS241_A, r) / _horner(AS241_B, r)
    tail = np.abs(q) > 0.425
    if tail.any():
        qt, ut = q[tail], u[tail]
        r = np.sqrt(-np.log(np.where(qt <= 0.0, ut, 1.0 - ut))) - 1.6
        xt = _horner(AS241_C, r) / _horner(AS241_D, r)
        x[tail] = np.where(qt < 0.0, -xt, xt)
    return x


def normal_pair_icdf(key: np.ndarray, tag: int, a: np.ndarray | int, b: np.ndarray | int):
    """Two independent N(0, 1) arrays by inversion of the two 32-bit halves of one hash
    (`normal_pair_icdf_scalar`), broadcasting key, a and b."""
    h = bits(key, tag, a, b)
    u1 = ((h >> _S32).astype(np.float64) + 0.5) * _TWO_M32
    u2 = ((h & _LOW32).astype(np.float64) + 0.5) * _TWO_M32
    return normal_icdf(u1), normal_icdf(u2)
