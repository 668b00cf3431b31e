"""The `rpf` agent kind (Ensemble RPF with the confidence criterion, Paper C): registered
here, its functions in `kind.py` (imported on first call: it loads torch)."""

from __future__ import annotations

from collections.abc import Callable

from tram.agents.dqn.kinds import dqn_step_cost
from tram.contract.agents import AgentKind, register_agent_kind


def _rpf(name: str) -> Callable:
    """tram.agents.ensemble.kind.<name>, imported on first call (it loads torch)."""

    def call(*args, **kwargs):
        from tram.agents.ensemble import kind

        return getattr(kind, name)(*args, **kwargs)

    return call


def _rpf_plan_thresholds(thresholds: dict, episodes: int) -> dict:
    from tram.agents.ensemble.calibration import plan_thresholds

    return plan_thresholds(thresholds, episodes)


def _rpf_stores_scores(thresholds: dict) -> bool:
    """As `tram.agents.ensemble.kind.build`: without the criterion (c_v_safe = inf)."""
    import math

    from tram.agents.ensemble.criterion import DEFAULT_CV_SAFE

    v = thresholds.get("c_v_safe", DEFAULT_CV_SAFE)
    return "c_v_safe_auto" not in thresholds and isinstance(v, float) and math.isinf(v)


RPF = register_agent_kind(
    AgentKind(
        name="rpf",
        description="Ensemble RPF with the confidence criterion (Paper C Alg. 2, eq. C.6; Table 2)",
        trainable=True,
        resolve=_rpf("resolve"),
        build=_rpf("build"),
        observation=lambda params: params.get("observation", "observed"),
        env_kinds=("paperC",),
        thresholds=("c_v_safe", "cv_mean_floor"),
        threshold_ranges={"c_v_safe": (0.0, float("inf"))},  # inf: no criterion
        train=_rpf("train"),
        episode_values=("fallback_used", "cv_mean", "cv_max"),
        train_family="rpf",
        train_step_cost=dqn_step_cost(0.5e-3, 23e-3),  # K = 10 members a step
        plan_thresholds=_rpf_plan_thresholds,
        stores_scores=_rpf_stores_scores,
        preload=("tram.agents.ensemble.train",),
    )
)
