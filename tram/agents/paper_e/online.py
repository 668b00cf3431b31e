"""The online loop of Paper E's learners: act in the target, re-estimate and re-plan on a
schedule, and measure reward and regret against the true target's optimal policy.

Re-estimation and re-planning happen after steps 1, 2, 4, ... below `replan_every` and then
every `replan_every` steps (Algorithm 6 re-plans every step; a period keeps 1e5 steps within
budget, and the doubling start keeps the first decisions informed). Between them the policy
is fixed, so a step is one lookup (tabular) or one matrix-vector product (linear).

Regret (§4.1, R = V* - V^pi) is measured per episode with common random numbers: the oracle
(the same planner on the true target model; `Oracle`) plays episode e of the same seed, whose
initial state and slips are functions of (seed, e) alone, and episode e's regret is its
return minus the agent's. The oracle's episodes run as one batch per chunk. For the linear
classes the same comparison of the planner's quadratic cost is the "cost regret": CartPole's
reward (one per step) saturates once both balance, its cost does not (Fig. 3).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tram.transfer.meta import choose_mlem, posterior_mlem

from .models import Transitions


def replan_steps(total: int, every: int) -> set[int]:
    """Steps after which the learner re-estimates and re-plans."""
    out, t = set(), 1
    while t < every and t <= total:
        out.add(t)
        t *= 2
    out.update(range(every, total + 1, every))
    return out


class Oracle:
    """Per-episode returns of the planner on the true model, episode e of the same seed."""

    def __init__(self, make_vec: Callable[[int], Any], mc, seed: int, chunk: int = 256):
        self.make_vec, self.mc, self.seed, self.chunk = make_vec, mc, int(seed), int(chunk)
        self.policy = mc.plan(mc.true_model())
        self.returns = np.zeros(0)
        self.costs = np.zeros(0)  # per-episode quadratic cost (linear classes), else zeros

    def upto(self, n: int) -> np.ndarray:
        while len(self.returns) < n:
            G, C = self._run(len(self.returns))
            self.returns = np.concatenate([self.returns, G])
            self.costs = np.concatenate([self.costs, C])
        return self.returns

    def _run(self, first: int) -> tuple[np.ndarray, np.ndarray]:
        vec = self.make_vec(self.chunk)
        obs, _ = vec.reset(seed=self.seed, options={"episode_start": first})
        G, C, running = np.zeros(self.chunk), np.zeros(self.chunk), np.zeros(self.chunk)
        done = np.zeros(self.chunk, bool)
        while not done.all():
            a, u = self.mc.act(self.policy, obs)
            obs, _, term, trunc, info = vec.step(a)
            if self.mc.cost is not None:
                running += np.where(done, 0.0, self.mc.cost(info["final_obs"], u))
            ended = (term | trunc) & ~done
            G[ended] = info["episode_return"][ended]
            C[ended] = running[ended]
            done |= term | trunc
        return G, C


# --- learners: update(new transitions, all statistics) -> policy ---------------------------


@dataclass
class Mlem:
    """MLEMTRL (Algorithm 6); with prior_p < 1, Meta-MLEMTRL (Algorithm 7)."""

    mc: Any
    sources: list[dict]
    optimizer: str
    prior_p: float
    rng: np.random.Generator
    w: np.ndarray = field(init=False)
    chose_mlem: list[bool] = field(default_factory=list)
    q: float = 1.0

    def __post_init__(self) -> None:
        self.estimator = self.mc.estimator(self.sources, self.optimizer)
        self.w = np.full(len(self.sources), 1.0 / len(self.sources))
        self.model = self.mc.mixture(self.w, self.sources)

    def update(self, batch: Transitions, stats, previous):
        self.w = self.mc.solve(self.estimator, stats)
        mu = self.mc.mixture(self.w, self.sources)
        model = mu
        if self.prior_p < 1.0:
            emp = self.mc.empirical(stats, mu)
            ll_m = self.mc.log_likelihood(mu, stats)
            ll_e = self.mc.log_likelihood(emp, stats, noise=mu.get("Sigma"))
            self.q = posterior_mlem(ll_m, ll_e, self.prior_p)
            chose = choose_mlem(self.q, self.rng)  # Algorithm 7 line 8, q computed once
            model = mu if chose else emp
            self.chose_mlem.append(chose)
        self.model = model
        return self.mc.plan(model, previous)

    def metrics(self) -> dict[str, float]:
        out = {f"w_{i}": float(x) for i, x in enumerate(self.w)}
        if self.prior_p < 1.0:
            out["q_mlem"] = float(self.q)
        return out


@dataclass
class Psrl:
    """PSRL (Osband et al. 2013): a model drawn from the posterior at every re-plan."""

    mc: Any
    posterior: Any
    rng: np.random.Generator

    def update(self, batch: Transitions, stats, previous):
        if self.mc.name == "tabular":
            s, s2 = self.mc.states(batch.obs), self.mc.states(batch.next_obs)
            self.posterior.update(s, batch.action.astype(np.int64).reshape(-1), batch.reward, s2)
            P, R = self.posterior.sample(self.rng)
            model = {"P": P, "R": R}
        else:
            self.posterior.update(type(stats).from_transitions(batch.obs, batch.u, batch.next_obs))
            F, sigma = self.posterior.sample(self.rng)
            A, B = self.posterior.split(F)
            model = {"A": A, "B": B, "Sigma": sigma}
        return self.mc.plan(model, previous)

    @property
    def model(self) -> dict:
        if self.mc.name == "tabular":
            P, R = self.posterior.mean()
            return {"P": P, "R": R}
        F, sigma = self.posterior.mean()
        A, B = self.posterior.split(F)
        return {"A": A, "B": B, "Sigma": sigma}

    def metrics(self) -> dict[str, float]:
        return {}


# --- the loop --------------------------------------------------------------------------------


def run_online(
    mc,
    learner,
    make_vec: Callable[[int], Any],
    seed: int,
    steps: int,
    cfg: dict[str, Any],
    on_progress=None,
) -> tuple[list[tuple[int, str, float]], dict[str, Any], Any]:
    """Run `learner` for `steps` decisions in one env of the target; (metrics, summary,
    final statistics). Metrics every `log_every` steps (and at the last): cumulative reward,
    cumulative regret over the episodes finished so far, episodes, the learner's own."""
    vec = make_vec(1)
    oracle = Oracle(make_vec, mc, seed, cfg["oracle_chunk"])
    obs, _ = vec.reset(seed=seed)
    obs_dim = obs.shape[1]
    buf = Transitions(
        np.zeros((steps, obs_dim)),
        np.zeros((steps, *np.shape(mc.act(oracle.policy, obs)[0])[1:])),
        np.zeros((steps, mc.input_dim())),
        np.zeros(steps),
        np.zeros((steps, obs_dim)),
    )
    noise_rng = np.random.default_rng([int(seed), 1])
    noise_sd = float(cfg.get("explore_noise", 0.0))
    eps = float(cfg.get("explore_eps", 0.0))
    replans = replan_steps(steps, cfg["replan_every"])
    log_every = cfg["log_every"]
    stats = mc.new_stats()
    policy = mc.plan(learner.model)
    last = 0
    cum_reward, regret, episodes = 0.0, 0.0, 0
    cost_regret, ep_cost = 0.0, 0.0
    metrics: list[tuple[int, str, float]] = []
    for t in range(steps):
        noise = noise_sd * noise_rng.standard_normal((1, mc.input_dim())) if noise_sd else None
        a, u = mc.act(policy, obs, noise)
        if eps and noise_rng.random() < eps:  # epsilon-greedy (discrete kinds only)
            a = noise_rng.integers(0, 2, size=1)
            u = (2.0 * a - 1.0)[:, None] if mc.name == "linear" else a.astype(float)[:, None]
        buf.obs[t] = obs[0]
        next_obs, r, term, trunc, info = vec.step(a)
        buf.action[t], buf.u[t], buf.reward[t] = a[0], u[0], r[0]
        buf.next_obs[t] = info["final_obs"][0]
        cum_reward += float(r[0])
        if mc.cost is not None:
            ep_cost += float(mc.cost(info["final_obs"], u)[0])
        if term[0] or trunc[0]:
            e = int(info["episode_index"][0])
            regret += float(oracle.upto(e + 1)[e] - info["episode_return"][0])
            cost_regret += ep_cost - float(oracle.costs[e])
            ep_cost = 0.0
            episodes += 1
        obs = next_obs
        n = t + 1
        if n in replans:
            batch = Transitions(*(x[last:n] for x in vars(buf).values()))
            stats = mc.add(stats, batch)
            policy = learner.update(batch, stats, policy)
            last = n
        if n % log_every == 0 or n == steps:
            metrics += [
                (n, "cumulative_reward", cum_reward),
                (n, "cumulative_regret", regret),
                (n, "episodes", float(episodes)),
            ]
            if mc.cost is not None:
                metrics.append((n, "cumulative_cost_regret", cost_regret))
            metrics += [(n, k, v) for k, v in learner.metrics().items()]
            if on_progress is not None:
                on_progress(n, steps)
    if last < steps:  # the tail after the last re-plan still counts as data
        stats = mc.add(stats, Transitions(*(x[last:steps] for x in vars(buf).values())))
    summary = {
        "cumulative_reward": cum_reward,
        "cumulative_regret": regret,
        "episodes": episodes,
        **({"cumulative_cost_regret": cost_regret} if mc.cost is not None else {}),
        "replans": len([t for t in replans if t <= steps]),
    }
    return metrics, summary, (stats, policy, oracle)
