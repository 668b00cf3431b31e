"""The `rpf` agent kind's functions (registered in tram.contract.agents): resolve, build, train.

Params: `observation` (an env kind's variant, default "observed"). Thresholds (evaluation-time
axes, one checkpoint evaluated at every value, never retrained): `c_v_safe` (default 0.2, inf =
no criterion, "auto" / "auto:P" = the P-th percentile of in-distribution c_v, `calibration.py`)
and `cv_mean_floor` (the guard of c_v's denominator, default 0.01). Without the criterion the
agent records every decision's c_v (run metrics "cv_chosen": the out-of-distribution AUROC).
"""

from __future__ import annotations

import math
from pathlib import Path

from tram.agents.ensemble.criterion import DEFAULT_CV_MEAN_FLOOR, DEFAULT_CV_SAFE

THRESHOLDS = ("c_v_safe", "cv_mean_floor")


def resolve(params: dict, train: dict) -> tuple[dict, dict]:
    from tram.agents.ensemble.config import resolve as resolve_train

    params = dict(params)
    observation = params.pop("observation", "observed")
    if not isinstance(observation, str):
        raise TypeError(
            f"param 'observation' must be a string (an observation variant of the "
            f"scenario's env kind), got {observation!r}"
        )
    if params:
        raise ValueError(
            f"unknown param(s) {', '.join(map(repr, params))} (valid: observation; "
            f"evaluation thresholds {', '.join(THRESHOLDS)} go in an experiment's "
            "`thresholds` table)"
        )
    return {"observation": observation}, resolve_train(train)


def build(
    params: dict,
    layout,
    checkpoint=None,
    thresholds=None,
    *,
    env=None,
    env_params=None,
    episode_seed=None,
):
    from tram.agents.ensemble.agent import RPFAgent
    from tram.agents.ensemble.calibration import calibrate, is_auto

    if checkpoint is None:
        raise ValueError("an rpf agent needs a trained checkpoint")
    thresholds = thresholds or {}
    calibration = None
    if is_auto(thresholds):  # c_v_safe = "auto": from in-distribution episodes of this checkpoint
        if env is None or env_params is None or episode_seed is None:
            raise ValueError("c_v_safe = auto needs the env kind, its params and the episode seed")
        calibration = calibrate(checkpoint, thresholds, env, env_params, episode_seed)
        c_v_safe = calibration.c_v_safe
    else:
        c_v_safe = float(thresholds.get("c_v_safe", DEFAULT_CV_SAFE))
    agent = RPFAgent.load(
        checkpoint,
        c_v_safe=c_v_safe,
        cv_mean_floor=thresholds.get("cv_mean_floor", DEFAULT_CV_MEAN_FLOOR),
        # without the criterion, keep every decision's c_v: the detector's scores (AUROC)
        record_steps=math.isinf(c_v_safe),
    )
    if calibration is not None:
        agent.resolved_thresholds = calibration.as_dict()
    return agent


def train(
    params: dict,
    train: dict,
    *,
    env,
    env_params: dict,
    seed: int,
    total_env_steps: int,
    checkpoint_path: Path,
    on_progress=None,
):
    from tram.agents.ensemble.config import split
    from tram.agents.ensemble.train import train_rpf
    from tram.contract.agents import TrainOutput

    dqn, rpf, loop = split(train)
    result = train_rpf(
        dqn,
        rpf,
        env,
        env_params,
        seed=seed,
        total_env_steps=total_env_steps,
        checkpoint_path=checkpoint_path,
        loop=loop,
        observation=params["observation"],
        on_progress=on_progress,
    )
    return TrainOutput(
        checkpoint=Path(checkpoint_path),
        metrics=list(result.metrics),
        wall_time_s=result.wall_time_s,
        env_steps=result.env_steps,
        grad_steps=result.grad_steps,
        summary={"stage_seconds": dict(result.timing), "episodes": result.episodes},
    )
