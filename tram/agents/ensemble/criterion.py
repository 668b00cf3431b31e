"""The confidence criterion of Ensemble RPF (Paper C §2.3, eq. C.6), in numpy over a batch.

    c_v(s, a) = std_k Q_k(s, a) / |mean_k Q_k(s, a)|          (coefficient of variation, §2.3)
    a*        = argmax_a mean_k Q_k(s, a)  s.t.  c_v(s, a) < c_v_safe,  a available  (C.6)
    a*        = a_safe  when no available action qualifies  (§2.3, §3.3)

Choices (docs/assumptions.md, "Ensemble RPF acting"): the standard deviation is the population
one (ddof 0) over the K members; the mean's absolute value is the denominator (a negative mean
would otherwise make every c_v negative, hence "confident"); and the denominator is floored at
`cv_mean_floor`, so that a mean Q near 0 gives a large but finite c_v (std / floor) instead of
a division by zero: with Q in about [-1, 1] (rewards +-1, jerk penalty summing to at most 1), a
floor of 0.01 is 1 % of the reward scale. `c_v_safe = inf` is the agent without the criterion
(argmax of the mean Q over the available actions: never a_safe).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_CV_SAFE = 0.2  # Paper C §4.1: from the 99th percentile 0.15 of in-distribution c_v
DEFAULT_CV_MEAN_FLOOR = 0.01


def coefficient_of_variation(
    q: np.ndarray, cv_mean_floor: float = DEFAULT_CV_MEAN_FLOOR
) -> tuple[np.ndarray, np.ndarray]:
    """(c_v, mean) over the member axis of q (K, E, A): both (E, A)."""
    if cv_mean_floor <= 0:
        raise ValueError(f"cv_mean_floor must be positive, got {cv_mean_floor}")
    q = np.asarray(q, np.float64)
    mean = q.mean(0)
    return q.std(0) / np.maximum(np.abs(mean), cv_mean_floor), mean


@dataclass
class Decision:
    """What eq. C.6 chose for each environment of a batch."""

    action: np.ndarray  # (E,) int64: a learner action, or the fallback index
    fallback: np.ndarray  # (E,) bool: a_safe was chosen
    cv_chosen: np.ndarray  # (E,) c_v of the chosen action (a_safe: the smallest available c_v)
    cv: np.ndarray  # (E, A) c_v of every action
    mean_q: np.ndarray  # (E, A)


def confident_actions(
    q: np.ndarray,
    action_mask: np.ndarray | None,
    c_v_safe: float,
    fallback_action: int,
    cv_mean_floor: float = DEFAULT_CV_MEAN_FLOOR,
) -> Decision:
    """Eq. C.6 for a batch: q is (K, E, A), `action_mask` (E, A) True = available."""
    cv, mean = coefficient_of_variation(q, cv_mean_floor)
    available = np.ones(mean.shape, bool) if action_mask is None else np.asarray(action_mask, bool)
    ok = available & (cv < c_v_safe)  # strict, as C.6
    best = np.where(ok, mean, -np.inf).argmax(-1)
    fallback = ~ok.any(-1)
    rows = np.arange(mean.shape[0])
    # a_safe has no Q of its own: record how uncertain the least uncertain available action was
    least = np.where(available, cv, np.inf).min(-1)
    return Decision(
        action=np.where(fallback, fallback_action, best).astype(np.int64),
        fallback=fallback,
        cv_chosen=np.where(fallback, least, cv[rows, best]),
        cv=cv,
        mean_q=mean,
    )
