"""Meta-MLEMTRL (thesis Paper E, Section 7, Algorithm 7): MLEMTRL's model or the empirical one.

Line 8 picks the MLEMTRL model mu with probability proportional to p exp(l_MLEM) and the
target's empirical model mu_hat with probability proportional to (1 - p) exp(l_Empirical), both
log-likelihoods of the same data D_t (so constants shared by both, such as E.4's multinomial
coefficients, cancel). p = 1 is MLEMTRL, p = 0 the empirical model.

`posterior_mlem` is that probability, computed in log space (the log-likelihoods are sums over
all transitions, far outside exp's range); `meta_select` samples as Algorithm 7 does;
`meta_mix` is the posterior-mean model (the expectation of the sampled model), for callers
that want a deterministic mixture.
"""

from __future__ import annotations

import numpy as np


def posterior_mlem(ll_mlem: float, ll_empirical: float, p: float) -> float:
    """P(MLEMTRL's model | D) = p e^l_M / (p e^l_M + (1 - p) e^l_E)."""
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"the prior p must be in [0, 1], got {p}")
    if p == 1.0:
        return 1.0
    if p == 0.0:
        return 0.0
    a = np.log(p) + ll_mlem
    b = np.log1p(-p) + ll_empirical
    if a == -np.inf and b == -np.inf:
        return p  # neither model explains the data: the prior decides
    return float(np.exp(a - np.logaddexp(a, b)))


def choose_mlem(q: float, rng) -> bool:
    """True with probability q (drawing nothing when q is 0 or 1)."""
    return bool(rng.random() < q) if 0.0 < q < 1.0 else q == 1.0


def meta_select(mlem_model, empirical_model, ll_mlem, ll_empirical, p, rng):
    """Algorithm 7, line 8: (model, True if MLEMTRL's) drawn by the posterior with prior p."""
    chose_mlem = choose_mlem(posterior_mlem(ll_mlem, ll_empirical, p), rng)
    return (mlem_model if chose_mlem else empirical_model), chose_mlem


def meta_mix(mlem_model, empirical_model, ll_mlem, ll_empirical, p) -> np.ndarray:
    """The posterior mean q mu + (1 - q) mu_hat, q = posterior_mlem (a valid model again)."""
    q = posterior_mlem(ll_mlem, ll_empirical, p)
    return q * np.asarray(mlem_model, dtype=float) + (1.0 - q) * np.asarray(
        empirical_model, dtype=float
    )
