"""`c_v_safe = "auto"`: the confidence threshold set per trained checkpoint (beyond Paper C).

Paper C §4.1 picked c_v_safe = 0.2 by hand, from the 99th percentile (about 0.15) of the
chosen action's c_v on in-distribution test episodes. Here that rule is applied to every
checkpoint:

    c_v_safe(auto, P) = percentile_P { c_v(s_t, a_t) : every decision t of the calibration
                        episodes, a_t chosen without the criterion (c_v_safe = inf) }

The calibration episodes are in distribution (the scenario's params with the env kind's
evaluation overrides reset, e.g. no `ood_speed`) and disjoint from every test stream: episodes
0..n-1 of episode seed `episode_seed + CALIBRATION_SEED_OFFSET`. An evaluation's thresholds
carry the percentile and n (`c_v_safe_auto`, `c_v_safe_auto_episodes`, `plan_thresholds`), so
its run key is a pure function of its config; the number it resolved to is stored with the run
(`RPFAgent.resolved_thresholds`, the run's summary).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

AUTO = "auto"
AUTO_AXIS = "c_v_safe_auto"  # threshold axis of an auto evaluation: the percentile P
AUTO_EPISODES = "c_v_safe_auto_episodes"  # ... and the number of calibration episodes n
DEFAULT_PERCENTILE = 99.0
#: calibration episodes are drawn from episode seed (evaluation seed + this): a stream no
#: evaluation (offset 1_000_003 from the run seed) or training (run seed) uses
CALIBRATION_SEED_OFFSET = 7_000_003


def parse_auto(value: Any) -> float | None:
    """The percentile of an auto value ("auto" = 99, "auto:95" = 95), None for a number;
    ValueError for any other string."""
    if not isinstance(value, str):
        return None
    text = value.strip().lower()
    head, sep, tail = text.partition(":")
    if head != AUTO or (sep and not tail):
        raise ValueError(
            f"c_v_safe {value!r} is neither a number nor 'auto' / 'auto:P' (P a percentile)"
        )
    try:
        p = float(tail) if sep else DEFAULT_PERCENTILE
    except ValueError:
        raise ValueError(f"c_v_safe {value!r}: the percentile P of 'auto:P' is no number") from None
    if not 0.0 < p <= 100.0:
        raise ValueError(f"c_v_safe {value!r}: the percentile must be in (0, 100], got {p:g}")
    return p


def plan_thresholds(thresholds: dict[str, Any], episodes: int) -> dict[str, Any]:
    """One evaluation's thresholds in canonical form: c_v_safe = "auto[:P]" becomes
    {c_v_safe_auto: P, c_v_safe_auto_episodes: n} (n = the evaluation's episode count), so
    the run key holds the rule and the episodes that define it; numbers pass unchanged."""
    words = [k for k, v in thresholds.items() if isinstance(v, str) and k != "c_v_safe"]
    if words:
        raise ValueError(f"threshold {words[0]!r} must be a number (only c_v_safe takes 'auto')")
    p = parse_auto(thresholds.get("c_v_safe"))
    if p is None:
        return thresholds
    out = {k: v for k, v in thresholds.items() if k != "c_v_safe"}
    return {**out, AUTO_AXIS: p, AUTO_EPISODES: float(episodes)}


def is_auto(thresholds: dict[str, Any]) -> bool:
    return AUTO_AXIS in (thresholds or {})


def threshold_from_sample(cv: np.ndarray, percentile: float) -> float:
    """The `percentile`-th percentile of a c_v sample (numpy's linear interpolation)."""
    cv = np.asarray(cv, np.float64).ravel()
    cv = cv[np.isfinite(cv)]
    if cv.size == 0:
        raise ValueError("no finite c_v in the calibration sample")
    return float(np.percentile(cv, percentile))


@dataclass(frozen=True)
class Calibration:
    """What an auto threshold resolved to, stored with the evaluation run."""

    c_v_safe: float
    percentile: float
    episodes: int
    episode_seed: int
    decisions: int  # size of the c_v sample

    def as_dict(self) -> dict[str, float]:
        return {k: (float(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def in_distribution(env_kind, env_params: dict[str, Any]) -> dict[str, Any]:
    """The env params without evaluation overrides: every override that is a param of the
    same name (Paper C's `ood_speed`) reset to None, its in-distribution value."""
    reset = {n: None for n in env_kind.eval_overrides if n in env_params}
    return env_kind.resolve({**env_params, **reset}) if reset else env_params


# One worker evaluates many jobs of one checkpoint (every OOD speed): calibrate each once.
_CACHE: dict[tuple, Calibration] = {}
_CACHE_SIZE = 64


def calibrate(
    checkpoint,
    thresholds: dict[str, Any],
    env_kind,
    env_params: dict[str, Any],
    episode_seed: int,
    batch_size: int = 256,
) -> Calibration:
    """Resolve an auto threshold for `checkpoint` (see the module docstring)."""
    import json

    from tram.agents.ensemble.agent import RPFAgent
    from tram.agents.ensemble.criterion import DEFAULT_CV_MEAN_FLOOR
    from tram.contract.rollout import evaluate

    p, n = float(thresholds[AUTO_AXIS]), int(thresholds[AUTO_EPISODES])
    seed = int(episode_seed) + CALIBRATION_SEED_OFFSET
    floor = thresholds.get("cv_mean_floor", DEFAULT_CV_MEAN_FLOOR)
    params = in_distribution(env_kind, env_params)
    key = (str(checkpoint), p, n, seed, floor, json.dumps(params, sort_keys=True, default=str))
    if key in _CACHE:
        return _CACHE[key]
    agent = RPFAgent.load(checkpoint, c_v_safe=math.inf, cv_mean_floor=floor, record_steps=True)
    evaluate(
        agent,
        lambda m: env_kind.make_vec(params, m, seed, agent.observation),
        n_episodes=n,
        batch_size=min(batch_size, n),
    )
    sample = agent.chosen_cv(n)
    out = Calibration(threshold_from_sample(sample, p), p, n, seed, int(sample.size))
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = out
    return out
