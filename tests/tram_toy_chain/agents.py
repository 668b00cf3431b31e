"""The toy paper's agent kinds: a scripted rule, and PSRL (an online learner, no evaluation).

PSRL (Osband et al.) samples an MDP from the posterior every episode — Dirichlet(1 + counts)
transitions, mean rewards — plans it by finite-horizon value iteration and acts greedily. Its
result is its training curve: the cumulative regret against the true model's optimal value,
per episode (metric unit "episodes").
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from tram.agents.scripted_kind import scripted_kind
from tram.contract.agents import AgentKind, TrainOutput, register_agent_kind


class Forward:
    """Always action 0 (move forward), for a batch of chains."""

    name = "forward"
    observation = "onehot"

    def __init__(self, layout=None):
        self.layout = layout

    def reset(self, new_episode, obs, info) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return np.zeros(len(obs), np.int64)


def plan(P: np.ndarray, R: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon value iteration: (policy[t, s], V[t, s])."""
    n = P.shape[0]
    V = np.zeros((horizon + 1, n))
    pi = np.zeros((horizon, n), np.int64)
    for t in range(horizon - 1, -1, -1):
        Q = R + P @ V[t + 1]
        pi[t], V[t] = Q.argmax(1), Q.max(1)
    return pi, V


def _resolve(params: dict, train: dict) -> tuple[dict, dict]:
    unknown = set(params) | (set(train) - {"prior"})
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} (valid: train.prior)")
    return {}, {"prior": float(train.get("prior", 1.0))}


def _train(params, train, *, env, env_params, seed, total_env_steps, checkpoint_path, **_):
    from tram_toy_chain.env import ChainParams

    start = time.perf_counter()
    p = ChainParams.from_dict(env_params)
    P_true, R_true = p.model()
    _, V_true = plan(P_true, R_true, p.horizon)
    n = p.n_states
    counts = np.zeros((n, 2, n))
    r_sum, r_n = np.zeros((n, 2)), np.zeros((n, 2))
    draws = np.random.default_rng(seed)
    vec = env.make_vec(env_params, 1, seed, "onehot")
    obs, info = vec.reset()
    regret, metrics = 0.0, []
    episodes = max(1, total_env_steps // p.horizon)
    for ep in range(episodes):
        P = np.stack(
            [[draws.dirichlet(train["prior"] + counts[s, a]) for a in (0, 1)] for s in range(n)]
        )
        pi, _ = plan(P, r_sum / np.maximum(r_n, 1.0), p.horizon)
        ret = 0.0
        for t in range(p.horizon):
            s = int(obs[0].argmax())
            a = int(pi[t, s])
            obs, r, term, trunc, info = vec.step(np.array([a]))
            s2 = int(info["final_obs"][0].argmax())
            counts[s, a, s2] += 1
            r_sum[s, a] += r[0]
            r_n[s, a] += 1
            ret += float(r[0])
        regret += V_true[0, 0] - ret
        metrics.append((ep + 1, "cumulative_regret", regret))
    np.savez(checkpoint_path, counts=counts)  # numpy appends .npz: an artifact of its own suffix
    return TrainOutput(
        checkpoint=Path(str(checkpoint_path) + ".npz"),
        metrics=metrics,
        wall_time_s=time.perf_counter() - start,
        env_steps=episodes * p.horizon,
        summary={"episodes": episodes, "torch_in_worker": "torch" in sys.modules},
        metric_unit="episodes",
    )


register_agent_kind(
    scripted_kind(
        "chain_forward", "tram_toy_chain.agents.Forward", "always forward", ("toy-chain",), "onehot"
    )
)
register_agent_kind(
    AgentKind(
        name="chain_psrl",
        description="posterior sampling RL (Dirichlet transitions), learning online",
        trainable=True,
        resolve=_resolve,
        build=lambda *a, **k: None,
        observation=lambda params: "onehot",
        env_kinds=("toy-chain",),
        train=_train,
        evaluates=False,
        train_family="psrl",
    )
)
