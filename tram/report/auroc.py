"""c_v as a detector of out-of-distribution states: its AUROC, in distribution against each
out-of-distribution set speed (beyond Paper C; reported beside Fig. 7 and in the table of
`tram eval`, `tram.report.eval_table`, for any override run that stored the scores).

Scores: the c_v of the chosen action at every decision step (the run metric "cv_chosen" that
Ensemble RPF records without the criterion, c_v_safe = inf, so that the states visited do not
depend on a threshold), of episodes 0..n-1 of the run. Positives: the decisions of an
evaluation at `ood_speed` = v; negatives: those of the in-distribution evaluation of the same
checkpoint on the same episode seed (the run whose config is the OOD run's without
`eval_overrides`). AUROC = P(score_ood > score_in) + P(equal) / 2 = U / (n_ood n_in), with U
the Mann-Whitney statistic of the OOD sample (scipy.stats.mannwhitneyu). One AUROC per
checkpoint (seed), then mean and sd over seeds (`tram.report.stats.mean_and_spread`). Every
decision of an OOD episode counts as OOD, also the early ones before any fast car is near ego,
so the per-decision AUROC is a lower bound on how well c_v separates the states that matter.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from scipy.stats import mannwhitneyu
from sqlalchemy import select

from tram.runner.plan import config_key
from tram.store.models import Metric, Run

SCORE = "cv_chosen"


def auroc(negative: np.ndarray, positive: np.ndarray) -> float:
    """P(positive > negative) + P(tie) / 2, from the Mann-Whitney U of `positive`."""
    pos, neg = np.asarray(positive, float).ravel(), np.asarray(negative, float).ravel()
    if pos.size == 0 or neg.size == 0:
        return math.nan
    u = mannwhitneyu(pos, neg, alternative="two-sided", method="asymptotic").statistic
    return float(u) / (pos.size * neg.size)


def reference_key(config: dict) -> str | None:
    """The key of the in-distribution run an override run is compared with (None without
    overrides)."""
    if not config.get("eval_overrides"):
        return None
    return config_key({k: v for k, v in config.items() if k != "eval_overrides"})


def samples(store, keys: Iterable[str]) -> dict[str, np.ndarray]:
    """Per finished run: its "cv_chosen" scores of episodes below its episode count (slots
    that ran past it are left out); runs without scores are absent."""
    keys = sorted(set(keys))
    out: dict[str, np.ndarray] = {}
    with store.session() as s:
        for i in range(0, len(keys), 500):
            chunk = keys[i : i + 500]
            n_of = {
                k: int((c or {}).get("episodes", 0))
                for k, c in s.execute(
                    select(Run.key, Run.config).where(Run.key.in_(chunk), Run.status == "done")
                ).all()
            }
            rows = s.execute(
                select(Metric.run_key, Metric.step, Metric.value).where(
                    Metric.run_key.in_(sorted(n_of)), Metric.name == SCORE
                )
            ).all()
            by: dict[str, list[float]] = {}
            for k, step, v in rows:
                if step < n_of[k] and v is not None:
                    by.setdefault(k, []).append(v)
            out.update({k: np.asarray(v, float) for k, v in by.items()})
    return out


def run_aurocs(store, runs: dict[str, dict]) -> dict[str, tuple[float, int, int]]:
    """For each override run (key -> config) with scores whose in-distribution reference has
    scores too: (AUROC, n_ood decisions, n_in decisions)."""
    refs = {k: reference_key(c) for k, c in runs.items()}
    refs = {k: r for k, r in refs.items() if r is not None}
    got = samples(store, set(refs) | set(refs.values()))
    return {
        k: (auroc(got[r], got[k]), int(got[k].size), int(got[r].size))
        for k, r in refs.items()
        if k in got and r in got
    }
