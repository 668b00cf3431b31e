"""Novel target tasks of a family, drawn by seed inside or outside the sources' hull (§4, §8).

A target scenario's params hold `target = { setting, sources = [ {task overrides}, ... ] }`
beside the family's task fields; the run's seed then names one novel task (seeds 0..9 are
Paper E's "10 novel tasks"), drawn here from the counter RNG (tag T_E_TARGET, keyed by the
seed), so a target is a function of (scenario, seed) alone and every agent of an experiment
meets the same ten.

- **realisable**: the model of sum_k w_k theta_k, w ~ Dirichlet(1) over the sources' task
  parameters theta_k. Exact in the model class where the model is linear in theta: Chain's
  transitions in the slips, the LQR's (A, B) in the stiffness. CartPole's linearised model is
  not linear in its physical constants, so its "realisable" draws lie close to, not in, the
  hull: the LP says by how much (recorded with the run).
- **non_realisable**: theta drawn from the family's wide range (Chain: one slip per state in
  [0, 0.5]; LQR: k ~ U(stiffness_range)^n; CartPole: `ranges`), redrawn until the model's
  realisability gap (sim/convex.py: L1 over the transition model, LP) is at least `min_gap`.

`draw_target` returns the task's params and what the run records: the setting, the weights
of a realisable draw, the LP's gap and whether the LP finds the task in the hull.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tram.sim import rng
from tram.sim.convex import in_convex_hull, realisability_gap

from .cartpole import CartPoleParams, linearize
from .chain import SLIP_RANGE, ChainParams, chain_model
from .lqr import LqrParams, linear_model
from .streams import T_E_TARGET

SETTINGS = ("realisable", "non_realisable")
TARGET_KEYS = ("setting", "sources", "min_gap", "max_tries", "ranges")
#: CartPole's non-realisable draws: (lo, hi) per physical constant (gymnasium's defaults
#: 0.5, 0.1, 1.0 lie inside)
CARTPOLE_RANGES = {"length": (0.25, 1.0), "masspole": (0.05, 0.5), "masscart": (0.5, 2.0)}


@dataclass(frozen=True)
class Family:
    params_type: type
    #: the transition model's parameters as one vector (the LP's and the gap's space)
    model_vector: Callable[[Any], np.ndarray]
    #: (params, w, sources) -> params of the mixed task parameters
    mix: Callable[[Any, np.ndarray, list], Any]
    #: (params, uniforms (n,), ranges) -> a task from the wide range
    wide: Callable[[Any, np.ndarray, dict], Any]
    n_uniforms: Callable[[Any], int]


def _chain_mix(base: ChainParams, w, sources) -> ChainParams:
    slips = sum(wk * s.slip_per_state() for wk, s in zip(w, sources))
    if np.allclose(slips, slips[0], rtol=0, atol=1e-15):
        return base.replace(slip=float(slips[0]), slips=[])
    return base.replace(slips=[float(p) for p in slips])


def _chain_wide(base: ChainParams, u, ranges) -> ChainParams:
    lo, hi = ranges.get("slip", SLIP_RANGE)
    return base.replace(slips=[float(lo + (hi - lo) * x) for x in u])


def _lqr_mix(base: LqrParams, w, sources) -> LqrParams:
    k = sum(wk * np.asarray(s.stiffness) for wk, s in zip(w, sources))
    return base.replace(stiffness=[float(x) for x in k], task_seed=None)


def _lqr_wide(base: LqrParams, u, ranges) -> LqrParams:
    lo, hi = ranges.get("stiffness", base.stiffness_range)
    return base.replace(stiffness=[float(lo + (hi - lo) * x) for x in u], task_seed=None)


def _cartpole_mix(base: CartPoleParams, w, sources) -> CartPoleParams:
    return base.replace(
        **{k: float(sum(wk * getattr(s, k) for wk, s in zip(w, sources))) for k in CARTPOLE_RANGES}
    )


def _cartpole_wide(base: CartPoleParams, u, ranges) -> CartPoleParams:
    r = {**CARTPOLE_RANGES, **ranges}
    return base.replace(
        **{k: float(r[k][0] + (r[k][1] - r[k][0]) * x) for k, x in zip(CARTPOLE_RANGES, u)}
    )


FAMILIES: dict[str, Family] = {
    "chain": Family(
        ChainParams, lambda p: chain_model(p)[0].ravel(), _chain_mix, _chain_wide,
        lambda p: p.n_states,
    ),
    "lqr": Family(
        LqrParams, lambda p: np.hstack(linear_model(p)).ravel(), _lqr_mix, _lqr_wide,
        lambda p: p.n_bodies,
    ),
    "cartpole": Family(
        CartPoleParams, lambda p: np.hstack(linearize(p)).ravel(), _cartpole_mix,
        _cartpole_wide, lambda p: len(CARTPOLE_RANGES),
    ),
}  # fmt: skip


def resolve_target(kind: str, params: dict[str, Any]) -> dict[str, Any]:
    """A target scenario's params with every default written out (task fields and target)."""
    fam = FAMILIES[kind]
    params = dict(params)
    target = dict(params.pop("target"))
    base = fam.params_type.from_dict(params)
    unknown = set(target) - set(TARGET_KEYS)
    if unknown:
        raise ValueError(
            f"unknown target key(s) {sorted(unknown)}; valid: {', '.join(TARGET_KEYS)}"
        )
    setting = target.get("setting")
    if setting not in SETTINGS:
        raise ValueError(f"target.setting must be one of {', '.join(SETTINGS)}, got {setting!r}")
    sources = target.get("sources")
    if not isinstance(sources, list) or len(sources) < 2:
        raise ValueError("target.sources must list at least two source tasks' params")
    # a source overrides the scenario's own task fields (not their resolution: an LQR source's
    # task_seed draws its own stiffness)
    resolved_sources = [fam.params_type.from_dict({**params, **dict(s)}).to_dict() for s in sources]
    ranges = {k: [float(x) for x in v] for k, v in dict(target.get("ranges", {})).items()}
    out = {
        "setting": setting,
        "sources": resolved_sources,
        "min_gap": float(target.get("min_gap", 1e-3)),
        "max_tries": int(target.get("max_tries", 10_000)),
        "ranges": ranges,
    }
    if out["min_gap"] < 0 or out["max_tries"] < 1:
        raise ValueError("target.min_gap must be >= 0 and target.max_tries >= 1")
    return {**base.to_dict(), "target": out}


def draw_target(kind: str, params: dict[str, Any], seed: int) -> tuple[dict[str, Any], dict]:
    """(the task's params, what the run records) of the target that `seed` names."""
    fam = FAMILIES[kind]
    params = dict(params)
    target = params.pop("target")
    base = fam.params_type.from_dict(params)
    sources = [fam.params_type.from_dict(s) for s in target["sources"]]
    X = np.stack([fam.model_vector(s) for s in sources])
    key = rng.episode_key(int(seed), np.zeros(1, np.int64))
    info: dict[str, Any] = {"setting": target["setting"], "task_seed": int(seed)}
    if target["setting"] == "realisable":
        u = rng.uniform(key, T_E_TARGET, 0, np.arange(len(sources)))
        e = -np.log1p(-u)  # Exp(1): normalised, a Dirichlet(1, ..., 1) draw
        w = e / e.sum()
        task = fam.mix(base, w, sources)
        info["draw_weights"] = [float(x) for x in w]
        attempts = 1
    else:
        n = fam.n_uniforms(base)
        for attempts in range(1, target["max_tries"] + 1):
            u = rng.uniform(key, T_E_TARGET, attempts, np.arange(n))
            task = fam.wide(base, u, target["ranges"])
            gap, _ = realisability_gap(fam.model_vector(task), X)
            if gap >= target["min_gap"]:
                break
        else:
            raise ValueError(
                f"no non-realisable {kind} task with a realisability gap >= {target['min_gap']} "
                f"in {target['max_tries']} draws: lower target.min_gap or widen target.ranges"
            )
    y = fam.model_vector(task)
    gap, w_proxy = realisability_gap(y, X)
    info.update(
        attempts=attempts,
        realisability_gap=gap,
        proxy_weights=[float(x) for x in w_proxy],
        in_hull=bool(in_convex_hull(y, X)),
    )
    return task.to_dict(), info
