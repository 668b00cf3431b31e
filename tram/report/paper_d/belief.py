"""Belief quality beyond Paper D (`tram report --belief`): how well the particle filter's
intention marginal predicts the true intention, by time since a car was first observed
(metrics of evaluation runs)."""

from __future__ import annotations

from collections.abc import Iterable

import pandas as pd
from sqlalchemy import select

from tram.store.db import Store
from tram.store.models import Metric, Run

SCORES = ("intention_brier", "intention_logloss", "intention_accuracy")


def belief_quality_frame(
    store: Store, scenario: str = "paperD-4cars", run_keys: Iterable[str] | None = None
) -> pd.DataFrame:
    """One row per (agent, age bin): count-weighted means over the agent's evaluation runs
    (only those in `run_keys`, an experiment plan's, where given)."""
    q = (
        select(Run.agent, Run.key, Metric.step, Metric.name, Metric.value)
        .join(Metric, Metric.run_key == Run.key)
        .where(
            Run.kind == "eval",
            Run.status == "done",
            Run.scenario == scenario,
            Metric.name.in_((*SCORES, "intention_count")),
        )
    )
    with store.session() as s:
        if run_keys is None:
            rows = s.execute(q).all()
        else:
            keys = sorted(set(run_keys))
            rows = [
                r
                for i in range(0, len(keys), 500)
                for r in s.execute(q.where(Run.key.in_(keys[i : i + 500]))).all()
            ]
    df = pd.DataFrame(rows, columns=["agent", "key", "age_s", "name", "value"])
    if df.empty:
        return df
    wide = df.pivot_table(
        index=["agent", "key", "age_s"], columns="name", values="value", aggfunc="first"
    ).reset_index()
    wide = wide.dropna(subset=["intention_count"])
    out = []
    for (agent, age), g in wide.groupby(["agent", "age_s"]):
        w = g["intention_count"]
        rec = {
            "agent": agent,
            "age_s": int(age),
            "runs": int(g["key"].nunique()),
            "car_steps": int(w.sum()),
        }
        for sc in SCORES:
            if sc in g:
                rec[sc.removeprefix("intention_")] = float((g[sc] * w).sum() / w.sum())
        out.append(rec)
    return pd.DataFrame.from_records(out).sort_values(["agent", "age_s"]).reset_index(drop=True)
