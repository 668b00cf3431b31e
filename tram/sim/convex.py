"""The L1 distance from a model to the convex hull of others, by a linear program.

Paper E §4.2: a target task is *realisable* when its model lies in the convex hull of the
source models, and its realisability gap is min_{w in simplex} |mu* - sum_k w_k mu_k|_1. The
simulators draw their target tasks by it (tram/sim/paper_e/targets.py) and MLEMTRL's
estimation reports it (tram/transfer/estimate.py re-exports these), so it sits at the bottom.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog


def project_simplex(w: np.ndarray) -> np.ndarray:
    """Clip a solver's nearly-feasible weights to >= 0 and renormalise to sum 1."""
    w = np.clip(np.asarray(w, dtype=float), 0.0, None)
    return w / w.sum()


def realisability_gap(target, sources) -> tuple[float, np.ndarray]:
    """min_{w in simplex} |target - sum_k w_k sources_k|_1 and its w, by a linear program.

    The thesis's realisability gap (Section 4.2: the L1 norm over the models' parameters,
    e.g. all transition probabilities). Variables [w (K), t (D)]: minimise sum t subject to
    -t <= X w - target <= t, sum w = 1, w >= 0.
    """
    X = np.asarray(sources, dtype=float)
    k = X.shape[0]
    X = X.reshape(k, -1).T  # (D, K)
    y = np.asarray(target, dtype=float).reshape(-1)
    if y.shape[0] != X.shape[0]:
        raise ValueError(f"target has {y.shape[0]} entries, each source {X.shape[0]}")
    d = X.shape[0]
    c = np.concatenate([np.zeros(k), np.ones(d)])
    eye = np.eye(d)
    A_ub = np.block([[X, -eye], [-X, -eye]])
    b_ub = np.concatenate([y, -y])
    A_eq = np.concatenate([np.ones(k), np.zeros(d)])[None, :]
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=[1.0], bounds=[(0, None)] * (k + d))
    if res.status != 0:
        raise RuntimeError(f"linprog failed: {res.message}")
    return float(res.fun), project_simplex(res.x[:k])


def in_convex_hull(target, sources, atol: float = 1e-8) -> bool:
    """Whether the target model lies in the convex hull of the sources (the realisable case)."""
    gap, _ = realisability_gap(target, sources)
    return gap <= atol * max(1.0, float(np.abs(np.asarray(target)).sum()))
