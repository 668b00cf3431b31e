"""Counter-based random numbers: every variate is a pure function of its coordinates.

A variate is ``hash(seed, episode, tag, a, b)`` with a splitmix64 finaliser, so any episode
can be regenerated from (run seed, episode index) alone, whatever the batch size or the slot
that ran it, and a whole batch is drawn with a handful of vectorised uint64 operations.

Coordinates: ``tag`` names the quantity (below); for car quantities ``a`` is the car slot and
``b`` its spawn generation; for observation noise ``a`` is the decision step and ``b`` the
car slot. The numpy functions take arrays, the ``*_scalar`` twins take Python ints and are used
by the reference implementation; both give bit-identical bits (and identical uniforms).
"""

from __future__ import annotations

import math

import numpy as np

MASK64 = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
M1 = 0xBF58476D1CE4E5B9
M2 = 0x94D049BB133111EB

# tags (8 bits)
T_INIT_P = 1  # initial position
T_V0 = 2  # initial speed
T_VDES = 3  # desired speed
T_ALPHA_B = 4  # IDM deceleration parameter
T_YIELD = 5  # intention
T_DELAY = 6  # respawn delay before this generation enters
T_CONFLICT = 7  # which initial car is the conflict car
T_NOISE = 8  # observation noise (D.13, D.14): one hash gives the (position, velocity) pair

_U64 = np.uint64
_S30, _S27, _S31, _S32, _S11 = _U64(30), _U64(27), _U64(31), _U64(32), _U64(11)
_M1, _M2, _GOLD = _U64(M1), _U64(M2), _U64(GOLDEN)
_LOW32 = _U64(0xFFFFFFFF)
_TWO_M53 = 2.0**-53
_TWO_M32 = 2.0**-32
_TWO_PI = 2.0 * math.pi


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


def normal_pair(key: np.ndarray, tag: int, a: np.ndarray | int, b: np.ndarray | int):
    """Two independent N(0, 1) arrays, broadcasting key, a and b (Box-Muller, one hash per pair)."""
    h = bits(key, tag, a, b)
    u1 = ((h >> _S32).astype(np.float64) + 1.0) * _TWO_M32
    u2 = (h & _LOW32).astype(np.float64) * _TWO_M32
    r = np.sqrt(-2.0 * np.log(u1))
    th = _TWO_PI * u2
    return r * np.cos(th), r * np.sin(th)
