"""Paper E's agent kinds: source models, MLEMTRL, Meta-MLEMTRL and PSRL (§5, §7, §8).

- `model_fit` trains a source model: it explores its source task (uniform actions; Gaussian
  controls on the LQR) in `fit_envs` envs at once and fits the task's model class
  (models.py); its artifact (.npz) is what the transfer runs start from, through
  experiments.toml's `train_from = { sources = [...] }`. `fit = "true"` writes the task's
  exact model instead (isolates the estimation from the source fit).
- `mlemtrl` and `meta_mlemtrl` (prior `prior_p`) learn online in the target from those
  sources; `psrl` learns from scratch. All three are online learners (evaluates=False): their
  result is the curve of cumulative reward and regret (online.py), metric unit "steps".

A run's summary records the target (its drawn params, setting, the LP's realisability gap
against the true sources and against the fitted ones), the final weights, the estimation
error and total deviation (L1 over the transition parameters, §6), the KL divergence from
the target to its best proxy in the hull (Fig. 3), and on tabular tasks the E.9 bound beside
the measured value gap.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from tram.contract.agents import AgentKind, TrainOutput, register_agent_kind
from tram.sim.convex import realisability_gap
from tram.sim.paper_e.kind import task_params
from tram.sim.paper_e.targets import draw_target
from tram.transfer.estimate import LinearGaussianStats
from tram.transfer.posterior import LinearGaussianPosterior, TabularPosterior

from .models import Transitions, load_model, model_class, save_model
from .online import Mlem, Psrl, run_online

ENV_KINDS = ("chain", "lqr", "cartpole")
PACKAGES = ("numpy", "scipy", "cvxpy", "clarabel")

#: the online learners' train keys, with defaults (docs/assumptions.md, Paper E)
ONLINE = {
    "gamma": 0.95,  # tabular planning's discount
    "replan_every": 100,  # re-estimate and re-plan every this many steps (doubling before)
    "log_every": 1000,  # metrics every this many steps
    "noise_floor": 1e-3,  # linear models: Sigma = residual covariance + noise_floor^2 I
    "explore_noise": 0.0,  # LQR: N(0, sd^2) added to the control while learning
    "explore_eps": 0.0,  # discrete kinds: a uniform action with this probability
    "cartpole_q": [1.0, 1.0, 10.0, 1.0],  # CartPole's planning cost (tram's choice)
    "cartpole_r": 0.1,
    "oracle_chunk": 256,  # the oracle's episodes per batch
}
MLEM = {**ONLINE, "optimizer": "clarabel"}
META = {**MLEM, "prior_p": 0.5}
PSRL = {
    **ONLINE,
    "alpha": 1.0,  # Dirichlet prior per transition entry
    "mu0": 0.0,  # Normal-Gamma reward prior (mean, kappa, shape, rate)
    "kappa0": 1.0,
    "a0": 1.0,
    "b0": 1.0,
    "V0_scale": 1.0,  # matrix-normal inverse-Wishart: column covariance V0 = scale I
    "Psi0_scale": 1e-4,  # IW scale Psi0 = scale I (prior noise variance)
}
FIT = {
    "fit": "data",  # "data": explore and fit; "true": the task's exact model
    "fit_envs": 16,  # envs explored at once
    "fit_noise": 1.0,  # LQR: exploration controls ~ N(0, sd^2)
    "smoothing": 0.1,  # tabular: Dirichlet(smoothing) added to the counts
    "noise_floor": 1e-3,
}
CHOICES = {"optimizer": ("clarabel", "slsqp"), "fit": ("data", "true")}


def _resolver(defaults: dict[str, Any]):
    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        if params:
            raise ValueError(f"takes no 'params' (its keys go in 'train': {', '.join(defaults)})")
        unknown = sorted(set(train) - set(defaults))
        if unknown:
            raise ValueError(f"unknown train key(s) {unknown} (valid: {', '.join(defaults)})")
        out = {**defaults, **train}
        for k, v in out.items():
            d = defaults[k]
            if isinstance(d, float) and isinstance(v, int) and not isinstance(v, bool):
                out[k] = v = float(v)
            if type(v) is not type(d):
                raise ValueError(f"train.{k} must be {type(d).__name__}, got {v!r}")
            if k in CHOICES and v not in CHOICES[k]:
                raise ValueError(f"train.{k} must be one of {', '.join(CHOICES[k])}, got {v!r}")
        for k in ("replan_every", "log_every", "oracle_chunk", "fit_envs"):
            if k in out and out[k] < 1:
                raise ValueError(f"train.{k} must be >= 1, got {out[k]}")
        if "prior_p" in out and not 0.0 <= out["prior_p"] <= 1.0:
            raise ValueError(f"train.prior_p must be in [0, 1], got {out['prior_p']}")
        if "gamma" in out and not 0.0 <= out["gamma"] < 1.0:
            raise ValueError(f"train.gamma must be in [0, 1), got {out['gamma']}")
        return {}, out

    return resolve


def _target(env, env_params: dict, seed: int) -> tuple[dict, dict]:
    """(the task's params, the target's record) of a run."""
    if "target" in env_params:
        task, info = draw_target(env.name, env_params, seed)
        return task, {"target": info, "task": task}
    return env_params, {"target": None, "task": env_params}


def _vec_factory(env, task: dict, seed: int):
    return lambda n: env.make_vec(task, n, seed, "state")


# --- source models ---------------------------------------------------------------------------


def _train_fit(params, train, *, env, env_params, seed, total_env_steps, checkpoint_path, **_):
    start = time.perf_counter()
    task = task_params(env.name, env_params, seed)
    mc = model_class(env.name, task, train)
    true = mc.true_model()
    if train["fit"] == "true":
        model, n = true, 0
    else:
        model, n = _explore_and_fit(env, mc, task, seed, total_env_steps, train)
    err = float(np.abs(mc.vector(model) - mc.vector(true)).sum())
    path = Path(str(checkpoint_path) + ".npz")
    save_model(path, model, env=env.name, task=task, transitions=n, fit=train["fit"])
    return TrainOutput(
        checkpoint=path,
        metrics=[(n, "model_error_l1", err)],
        wall_time_s=time.perf_counter() - start,
        env_steps=n,
        summary={"model_error_l1": err, "transitions": n, "fit": train["fit"]},
        metric_unit="steps",
    )


def _explore_and_fit(env, mc, task, seed, total_env_steps, train):
    E = min(train["fit_envs"], total_env_steps)
    steps = max(1, total_env_steps // E)
    vec = env.make_vec(task, E, seed, "state")
    obs, _ = vec.reset(seed=seed)
    rng = np.random.default_rng([int(seed), 2])
    stats = mc.new_stats()
    for _ in range(steps):
        if mc.name == "linear" and env.name == "lqr":
            a = train["fit_noise"] * rng.standard_normal((E, mc.input_dim()))
            u = a
        else:
            a = rng.integers(0, 2, size=E)
            u = (2.0 * a - 1.0)[:, None] if mc.name == "linear" else a[:, None].astype(float)
        next_obs, r, _, _, info = vec.step(a)
        batch = Transitions(obs, a, u, r, info["final_obs"])
        stats = mc.add(stats, batch)
        obs = next_obs
    return mc.fit(stats), steps * E


# --- transfer and from-scratch learners --------------------------------------------------------


def _sources(env, mc, sources: dict[str, list], declared: list[dict] | None) -> list[dict]:
    """The source models train_from hands over, checked against the tasks whose hull the
    target was drawn in (the scenario's target.sources), where it has one."""
    paths = sources.get("sources") or []
    if len(paths) < 2:
        raise ValueError("MLEMTRL needs at least two source models: train_from.sources")
    models, metas = [], []
    for p in paths:
        model, meta = load_model(p)
        if meta.get("env") != env.name:
            raise ValueError(f"source model {Path(p).name} is of env {meta.get('env')!r}")
        models.append(model)
        metas.append(meta)
    if declared is not None:
        wanted = [model_class(env.name, s, {}) for s in declared]
        fitted = [model_class(env.name, meta["task"], {}) for meta in metas]
        same = len(wanted) == len(fitted) and all(
            np.allclose(mc.vector(a.true_model()), mc.vector(b.true_model()), atol=1e-12)
            for a, b in zip(wanted, fitted)
        )
        if not same:
            raise ValueError(
                "train_from.sources are not the tasks of the scenario's target.sources: list "
                "the same source tasks, in the same order, in both"
            )
    return models


def _learn(algo, train, env, env_params, seed, total_env_steps, checkpoint_path, progress, sources):
    start = time.perf_counter()
    task, rec = _target(env, env_params, seed)
    mc = model_class(env.name, task, train)
    rng = np.random.default_rng([int(seed), 3])
    if algo == "psrl":
        learner: Any = Psrl(mc, _posterior(mc, train), rng)
        source_models = None
    else:
        declared = env_params["target"]["sources"] if "target" in env_params else None
        source_models = _sources(env, mc, sources or {}, declared)
        prior_p = train["prior_p"] if algo == "meta_mlemtrl" else 1.0
        learner = Mlem(mc, source_models, train["optimizer"], prior_p, rng)
    metrics, summary, (stats, policy, oracle) = run_online(
        mc, learner, _vec_factory(env, task, seed), seed, total_env_steps, train, progress
    )
    summary.update(_diagnostics(mc, learner, source_models, stats, policy))
    summary.update(rec)
    summary["algorithm"] = algo
    state = {f"w_{i}": w for i, w in enumerate(getattr(learner, "w", []))}
    path = Path(str(checkpoint_path) + ".npz")
    np.savez(path, policy=np.asarray(policy), **state)
    return TrainOutput(
        checkpoint=path,
        metrics=metrics,
        wall_time_s=time.perf_counter() - start,
        env_steps=total_env_steps,
        summary=summary,
        metric_unit="steps",
    )


def _train_transfer(algo: str):
    """MLEMTRL's train: it takes `sources` (train_from), the source models' artifacts."""

    def train(params, train, *, env, env_params, seed, total_env_steps, checkpoint_path,
              on_progress=None, sources=None, **_):  # fmt: skip
        return _learn(
            algo, train, env, env_params, seed, total_env_steps, checkpoint_path, on_progress,
            sources,
        )  # fmt: skip

    return train


def _train_psrl(params, train, *, env, env_params, seed, total_env_steps, checkpoint_path,
                on_progress=None, **_):  # fmt: skip
    """PSRL's train: from scratch, so no `sources` (a scenario's train_from passes it by)."""
    return _learn(
        "psrl", train, env, env_params, seed, total_env_steps, checkpoint_path, on_progress, None
    )


def _posterior(mc, train):
    if mc.name == "tabular":
        return TabularPosterior(
            mc.S, mc.A, train["alpha"], train["mu0"], train["kappa0"], train["a0"], train["b0"]
        )
    return LinearGaussianPosterior(
        mc.ds, mc.du, V0_scale=train["V0_scale"], Psi0_scale=train["Psi0_scale"]
    )


def _diagnostics(mc, learner, sources, stats, policy) -> dict[str, Any]:
    """Beyond the paper: realisability gap, estimation error, KL to the best proxy, E.9."""
    true = mc.true_model()
    y = mc.vector(true)
    final = learner.model
    out: dict[str, Any] = {
        "total_deviation_l1": float(np.abs(mc.vector(final) - y).sum()),
    }
    if sources is not None:
        X = np.stack([mc.vector(m) for m in sources])
        gap, w_lp = realisability_gap(y, X)
        proxy = _best_proxy(mc, sources, stats, true)
        est = mc.mixture(learner.w, sources)
        out.update(
            weights=[float(w) for w in learner.w],
            realisability_gap_fitted=gap,
            lp_weights_fitted=[float(w) for w in w_lp],
            proxy_weights=[float(w) for w in proxy["w"]],
            estimation_error_l1=float(np.abs(mc.vector(est) - mc.vector(proxy["model"])).sum()),
            kl_best_proxy=_kl(mc, true, proxy["model"], stats),
        )
        # solves where Clarabel failed and SLSQP (the paper's optimiser) answered
        out["clarabel_fallbacks"] = int(learner.estimator.fallbacks)
        if getattr(learner, "chose_mlem", None):
            out["meta_chose_mlem_fraction"] = float(np.mean(learner.chose_mlem))
        if mc.name == "tabular":
            out.update(_e9(mc, true, policy, out["estimation_error_l1"], gap))
    return out


def _best_proxy(mc, sources, stats, true) -> dict:
    """The hull's model closest to the target in KL under the run's own visitation: the MLE
    of noise-free data (expected counts; x' = F* z exactly) with the run's inputs."""
    est = mc.estimator(sources, "clarabel")
    if mc.name == "tabular":
        n_sa = stats["counts"].sum(axis=-1, keepdims=True)
        w = est.solve(n_sa * true["P"])
    else:
        F = np.hstack([true["A"], true["B"]])
        ideal = LinearGaussianStats(stats.szz, stats.szz @ F.T, F @ stats.szz @ F.T, stats.n)
        w = est.solve(ideal)
    return {"w": w, "model": mc.mixture(w, sources)}


def _kl(mc, true, proxy, stats) -> float:
    """Mean KL(target || proxy) per transition under the run's visitation."""
    if mc.name == "tabular":
        n_sa = stats["counts"].sum(axis=-1)
        P, Q = true["P"], proxy["P"]
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(P > 0, P * (np.log(P) - np.log(np.maximum(Q, 1e-300))), 0.0)
        return float((n_sa * terms.sum(axis=-1)).sum() / max(n_sa.sum(), 1.0))
    dF = np.hstack([true["A"] - proxy["A"], true["B"] - proxy["B"]])
    si = np.linalg.inv(proxy["Sigma"])
    return float(0.5 * np.trace(si @ dF @ stats.szz @ dF.T) / max(stats.n, 1))


def _e9(mc, true, policy, eps_estim: float, eps_realise: float) -> dict[str, float]:
    """E.9: |V* - V^pi_hat|_inf <= 3 (eps_estim + eps_realise) / (1 - gamma)^2 for rewards
    in [0, 1]; Chain's rewards are scaled by their maximum, so the bound is multiplied by it."""
    v_star = mc.values(true)
    v_pi = mc.values(true, np.asarray(policy))
    r_max = float(np.max(np.abs(true["R"]))) or 1.0
    bound = 3.0 * (eps_estim + eps_realise) / (1.0 - mc.gamma) ** 2 * r_max
    return {"value_gap": float(np.max(np.abs(v_star - v_pi))), "e9_bound": float(bound)}


def _kind(name: str, description: str, defaults: dict, train, family: str) -> AgentKind:
    return register_agent_kind(
        AgentKind(
            name=name,
            description=description,
            trainable=True,
            resolve=_resolver(defaults),
            build=_no_build,
            observation=lambda params: "state",
            env_kinds=ENV_KINDS,
            train=train,
            evaluates=False,
            train_family=family,
            actions=("discrete", "box"),
            observation_forms=("flat",),
            preload=("tram.agents.paper_e.kinds",),
            packages=PACKAGES,
            train_step_cost=lambda train: 2e-4,
        )
    )


def _no_build(*_a, **_k):
    raise ValueError("Paper E's learners are judged by their training curves: nothing to evaluate")


MODEL_FIT = _kind(
    "model_fit",
    "Paper E: a source task's model (tabular counts or least squares), fitted from exploration",
    FIT,
    _train_fit,
    "model_fit",
)
MLEMTRL = _kind(
    "mlemtrl",
    "Paper E Algorithm 6: ML weights over source models (cvxpy + Clarabel), then planning",
    MLEM,
    _train_transfer("mlemtrl"),
    "mlemtrl",
)
META_MLEMTRL = _kind(
    "meta_mlemtrl",
    "Paper E Algorithm 7: MLEMTRL's model or the empirical one, by posterior with prior p",
    META,
    _train_transfer("meta_mlemtrl"),
    "mlemtrl",
)
PSRL_KIND = _kind(
    "psrl",
    "Paper E's baseline: posterior sampling RL from scratch (Dirichlet / Normal-Gamma, MNIW)",
    PSRL,
    _train_psrl,
    "psrl",
)
