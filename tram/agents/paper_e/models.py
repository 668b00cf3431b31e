"""Paper E's two model classes as the learners see them: tabular (Chain) and linear-Gaussian
(LQR, CartPole linearised at upright).

A `ModelClass` turns a batch of the env's transitions into sufficient statistics, fits a
source model from them, builds MLEMTRL's estimator over source models, mixes models by
weights, gives the target's empirical model and the data's log-likelihood, plans (value
iteration E.8, or the Riccati gain) and acts. Everything works on arrays of transitions; the
online loop (online.py) only stores rows.

A model is a dict of arrays: tabular {"P" (S, A, S), "R" (S, A)}; linear {"A", "B", "Sigma"}.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tram.sim.paper_e.cartpole import CartPoleParams, linearize
from tram.sim.paper_e.chain import ChainParams, chain_model
from tram.sim.paper_e.lqr import LqrParams, cost_matrices, linear_model
from tram.transfer.estimate import (
    LinearGaussianMLE,
    LinearGaussianStats,
    TabularMLE,
    empirical_linear,
    empirical_tabular,
    linear_log_likelihood,
    mix,
    tabular_log_likelihood,
)
from tram.transfer.planning import lqr_gain, value_iteration


@dataclass
class Transitions:
    """Rows of (obs, env action, model input, reward, next obs) — next obs is the state the
    step reached (gymnasium's final observation where the episode ended there)."""

    obs: np.ndarray
    action: np.ndarray
    u: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray


class TabularClass:
    """Chain: product-multinomial transitions, expected rewards R(s, a), planned by value
    iteration with discount `gamma` (the stationary greedy policy)."""

    name = "tabular"

    def __init__(self, task: ChainParams, cfg: dict[str, Any]):
        self.task, self.S, self.A = task, task.n_states, 2
        self.gamma = float(cfg.get("gamma", 0.95))
        self.smoothing = float(cfg.get("smoothing", 0.0))

    # --- data -------------------------------------------------------------------------
    def input_dim(self) -> int:
        return 1

    def states(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs).argmax(axis=-1)

    def new_stats(self) -> dict[str, np.ndarray]:
        z = np.zeros((self.S, self.A))
        return {"counts": np.zeros((self.S, self.A, self.S)), "r_sum": z.copy(), "r_n": z.copy()}

    def add(self, stats: dict, tr: Transitions) -> dict:
        s, s2 = self.states(tr.obs), self.states(tr.next_obs)
        a = tr.action.astype(np.int64).reshape(-1)
        np.add.at(stats["counts"], (s, a, s2), 1.0)
        np.add.at(stats["r_sum"], (s, a), tr.reward)
        np.add.at(stats["r_n"], (s, a), 1.0)
        return stats

    # --- models -----------------------------------------------------------------------
    def true_model(self) -> dict[str, np.ndarray]:
        P, R = chain_model(self.task)
        return {"P": P, "R": R}

    def fit(self, stats: dict) -> dict[str, np.ndarray]:
        """A source model from its task's data: the posterior mean under a symmetric
        Dirichlet(`smoothing`) (0: the empirical model), mean rewards (0 where unseen)."""
        c = stats["counts"] + self.smoothing
        P = empirical_tabular(c)
        R = stats["r_sum"] / np.maximum(stats["r_n"], 1.0)
        return {"P": P, "R": R}

    def vector(self, model: dict) -> np.ndarray:
        """The model's transition parameters (the LP's and the errors' space, §6)."""
        return np.asarray(model["P"]).ravel()

    def estimator(self, sources: list[dict], method: str) -> TabularMLE:
        return TabularMLE(np.stack([m["P"] for m in sources]), method=method)

    def solve(self, estimator: TabularMLE, stats: dict) -> np.ndarray:
        return estimator.solve(stats["counts"])

    def mixture(self, w: np.ndarray, sources: list[dict]) -> dict[str, np.ndarray]:
        return {k: mix(w, np.stack([m[k] for m in sources])) for k in ("P", "R")}

    def empirical(self, stats: dict, prior: dict) -> dict[str, np.ndarray]:
        """The target's own ML model; unseen (s, a) keep `prior`'s rows and rewards."""
        n = stats["counts"].sum(axis=-1)
        seen = n > 0
        P = np.where(seen[..., None], empirical_tabular(stats["counts"]), prior["P"])
        R = np.where(seen, stats["r_sum"] / np.maximum(stats["r_n"], 1.0), prior["R"])
        return {"P": P, "R": R}

    def log_likelihood(self, model: dict, stats: dict, noise=None) -> float:
        return tabular_log_likelihood(model["P"], stats["counts"])

    cost = None  # rewards only: no quadratic cost to compare

    # --- planning and acting ----------------------------------------------------------
    def plan(self, model: dict, previous=None) -> np.ndarray:
        return value_iteration(model["P"][None], model["R"][None], gamma=self.gamma).policy[0]

    def act(self, policy: np.ndarray, obs: np.ndarray, noise=None):
        """(env actions, model inputs) of a batch of observations (discrete actions: no
        control noise to add)."""
        a = policy[self.states(obs)]
        return a, a.astype(np.float64)[:, None]

    def values(self, model: dict, policy: np.ndarray | None = None) -> np.ndarray:
        """V of `policy` (default: the optimal) in `model`, discounted by gamma."""
        P, R = model["P"], model["R"]
        if policy is None:
            return value_iteration(P[None], R[None], gamma=self.gamma).values[0]
        idx = np.arange(self.S)
        P_pi, R_pi = P[idx, policy], R[idx, policy]
        return np.linalg.solve(np.eye(self.S) - self.gamma * P_pi, R_pi)


class LinearClass:
    """LQR and CartPole: x' = A x + B u + N(0, Sigma), planned by the discrete ARE.

    LQR: u is the env's control, a = -K x (+ N(0, explore_noise^2) while learning); Q, R are
    the task's reward (lqr.cost_matrices). CartPole: u = -1 / +1 for push left / right, the
    action is the sign of -K x; Q = diag(`cartpole_q`), R = `cartpole_r` (tram's choice).
    """

    name = "linear"

    def __init__(self, kind: str, task, cfg: dict[str, Any]):
        self.kind, self.task = kind, task
        self.noise_floor = float(cfg.get("noise_floor", 1e-3))
        self.explore_noise = float(cfg.get("explore_noise", 0.0))
        if kind == "lqr":
            assert isinstance(task, LqrParams)
            self.ds, self.du = task.state_dim, task.n_actuators
            self.Q, self.R = cost_matrices(task)
        else:
            assert isinstance(task, CartPoleParams)
            self.ds, self.du = 4, 1
            self.Q = np.diag(np.asarray(cfg.get("cartpole_q", [1.0, 1.0, 10.0, 1.0]), float))
            self.R = np.atleast_2d(float(cfg.get("cartpole_r", 0.1)))

    def input_dim(self) -> int:
        return self.du

    def new_stats(self) -> LinearGaussianStats:
        dz = self.ds + self.du
        return LinearGaussianStats(
            np.zeros((dz, dz)), np.zeros((dz, self.ds)), np.zeros((self.ds, self.ds)), 0
        )

    def add(self, stats: LinearGaussianStats, tr: Transitions) -> LinearGaussianStats:
        return stats + LinearGaussianStats.from_transitions(
            np.asarray(tr.obs, float), tr.u, np.asarray(tr.next_obs, float)
        )

    def true_model(self) -> dict[str, np.ndarray]:
        if self.kind == "lqr":
            A, B = linear_model(self.task)
        else:
            A, B = linearize(self.task)
        return {"A": A, "B": B, "Sigma": self.noise_floor**2 * np.eye(self.ds)}

    def fit(self, stats: LinearGaussianStats) -> dict[str, np.ndarray]:
        """Least squares, its residual covariance plus noise_floor^2 I (the LQR's own steps
        are noise-free, and a singular Sigma has no likelihood)."""
        F, resid = empirical_linear(stats)
        sigma = 0.5 * (resid + resid.T) + self.noise_floor**2 * np.eye(self.ds)
        return {"A": F[:, : self.ds], "B": F[:, self.ds :], "Sigma": sigma}

    def vector(self, model: dict) -> np.ndarray:
        return np.hstack([model["A"], model["B"]]).ravel()

    def shared_sigma(self, sources: list[dict]) -> np.ndarray:
        return np.mean([m["Sigma"] for m in sources], axis=0)

    def estimator(self, sources: list[dict], method: str) -> LinearGaussianMLE:
        A = np.stack([m["A"] for m in sources])
        B = np.stack([m["B"] for m in sources])
        return LinearGaussianMLE(A, B, self.shared_sigma(sources), method=method)

    def solve(self, estimator: LinearGaussianMLE, stats: LinearGaussianStats) -> np.ndarray:
        return estimator.solve(stats)

    def mixture(self, w: np.ndarray, sources: list[dict]) -> dict[str, np.ndarray]:
        out = {k: mix(w, np.stack([m[k] for m in sources])) for k in ("A", "B")}
        out["Sigma"] = self.shared_sigma(sources)
        return out

    def empirical(self, stats: LinearGaussianStats, prior: dict) -> dict[str, np.ndarray]:
        """Least squares on the target's data (the prior's model before there is any)."""
        if stats.n <= self.ds + self.du:
            return dict(prior)
        F, _ = empirical_linear(stats)
        return {"A": F[:, : self.ds], "B": F[:, self.ds :], "Sigma": prior["Sigma"]}

    def cost(self, next_obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The planner's quadratic cost x'^T Q x' + u^T R u per row (the LQR's is its reward's:
        1 - cost; CartPole's reward saturates at one per step, its cost does not)."""
        x = np.asarray(next_obs, float)
        return np.einsum("ei,ij,ej->e", x, self.Q, x) + np.einsum("ei,ij,ej->e", u, self.R, u)

    def log_likelihood(self, model: dict, stats: LinearGaussianStats, noise=None) -> float:
        sigma = model["Sigma"] if noise is None else noise
        return linear_log_likelihood(np.hstack([model["A"], model["B"]]), sigma, stats)

    def plan(self, model: dict, previous=None) -> np.ndarray:
        """K of a = -K x; a model with no stabilising gain keeps the previous one (zero at
        first), as a sampled PSRL model can be."""
        try:
            K, _ = lqr_gain(model["A"], model["B"], self.Q, self.R)
            return K
        except (ValueError, np.linalg.LinAlgError):
            return previous if previous is not None else np.zeros((self.du, self.ds))

    def act(self, K: np.ndarray, obs: np.ndarray, noise: np.ndarray | None = None):
        """(env actions, model inputs) of a batch of observations."""
        v = -np.asarray(obs, float) @ K.T
        if self.kind == "lqr":
            if noise is not None:
                v = v + noise
            return v, v
        a = (v[:, 0] > 0).astype(np.int64)
        return a, (2.0 * a - 1.0)[:, None]


def model_class(kind: str, task_params: dict[str, Any], cfg: dict[str, Any]):
    """The model class of env kind `kind` for one task."""
    if kind == "chain":
        return TabularClass(ChainParams.from_dict(task_params), cfg)
    if kind == "lqr":
        return LinearClass(kind, LqrParams.from_dict(task_params), cfg)
    if kind == "cartpole":
        return LinearClass(kind, CartPoleParams.from_dict(task_params), cfg)
    raise ValueError(f"Paper E's learners act in chain, lqr and cartpole, not {kind!r}")


def save_model(path, model: dict[str, np.ndarray], **meta: Any) -> None:
    """A source model as .npz: its arrays and, as JSON text, what it was fitted from."""
    import json

    np.savez(path, **model, meta=np.array(json.dumps(meta, sort_keys=True)))


def load_model(path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    import json

    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        return {k: z[k].copy() for k in z.files if k != "meta"}, meta
