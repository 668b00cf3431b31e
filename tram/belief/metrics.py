"""Quality of the intention estimate (beyond the paper, which shows one example in Fig. 6).

The marginal P(yield) of eq. D.19 is scored against the simulator's ground-truth intention
with the Brier score (P - y)^2 and the log loss -[y log P + (1 - y) log(1 - P)], binned by the
time since the car was first observed (seconds = decision steps * dt). `IntentionScorer`
accumulates sums over a whole evaluation; `rows()` gives (seconds, name, value) metric rows.
"""

from __future__ import annotations

import numpy as np

LOG_EPS = 1e-6  # P is clipped to [eps, 1 - eps] in the log loss


def score_intentions(p_yield: np.ndarray, truth: np.ndarray, present: np.ndarray | None = None):
    """Per-car Brier score and log loss, (E, N) each, NaN where no car or no ground truth.

    p_yield: (E, N) P(yield); truth: (E, N) 1 = yield, 0 = take way, -1 = absent.
    """
    p = np.asarray(p_yield, np.float64)
    y = np.asarray(truth)
    ok = (y >= 0) & np.isfinite(p)
    if present is not None:
        ok &= np.asarray(present, bool)
    yf = (y == 1).astype(np.float64)
    brier = (p - yf) ** 2
    pc = np.clip(p, LOG_EPS, 1.0 - LOG_EPS)
    logloss = -(yf * np.log(pc) + (1.0 - yf) * np.log1p(-pc))
    return np.where(ok, brier, np.nan), np.where(ok, logloss, np.nan)


class IntentionScorer:
    """Running Brier / log-loss / accuracy sums per age bin (decision steps since first seen)."""

    def __init__(self, dt_decision: float = 2.0, max_age: int = 64):
        self.dt = float(dt_decision)
        self.max_age = int(max_age)  # older cars share the last bin
        k = self.max_age + 1
        self.n = np.zeros(k, np.int64)
        self.brier = np.zeros(k)
        self.logloss = np.zeros(k)
        self.correct = np.zeros(k)

    def add(
        self,
        p_yield: np.ndarray,
        truth: np.ndarray,
        age: np.ndarray,
        present: np.ndarray | None = None,
    ) -> None:
        """Score one decision step of a batch: p_yield, truth, age (E, N)."""
        b, ll = score_intentions(p_yield, truth, present)
        ok = np.isfinite(b)
        if not ok.any():
            return
        a = np.minimum(np.asarray(age)[ok], self.max_age)
        y = np.asarray(truth)[ok] == 1
        self.n += np.bincount(a, minlength=self.n.size)
        self.brier += np.bincount(a, b[ok], minlength=self.n.size)
        self.logloss += np.bincount(a, ll[ok], minlength=self.n.size)
        self.correct += np.bincount(
            a, ((np.asarray(p_yield)[ok] > 0.5) == y).astype(np.float64), minlength=self.n.size
        )

    def rows(self) -> list[tuple[int, str, float]]:
        """(seconds since first observation, name, value) for every non-empty bin:
        intention_brier, intention_logloss, intention_accuracy (P > 0.5 on the true side),
        intention_count (scored car-steps)."""
        out: list[tuple[int, str, float]] = []
        for a in np.nonzero(self.n)[0]:
            t = int(round(a * self.dt))
            n = float(self.n[a])
            out += [
                (t, "intention_brier", float(self.brier[a] / n)),
                (t, "intention_logloss", float(self.logloss[a] / n)),
                (t, "intention_accuracy", float(self.correct[a] / n)),
                (t, "intention_count", n),
            ]
        return out

    def summary(self) -> dict[str, float]:
        """Means over every scored car-step."""
        n = float(self.n.sum())
        if n == 0:
            return {
                "intention_brier": float("nan"),
                "intention_logloss": float("nan"),
                "intention_accuracy": float("nan"),
                "intention_count": 0.0,
            }
        return {
            "intention_brier": float(self.brier.sum() / n),
            "intention_logloss": float(self.logloss.sum() / n),
            "intention_accuracy": float(self.correct.sum() / n),
            "intention_count": n,
        }

    def reset(self) -> None:
        for a in (self.n, self.brier, self.logloss, self.correct):
            a[...] = 0
