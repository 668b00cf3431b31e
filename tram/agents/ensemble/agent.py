"""The trained Ensemble RPF as a batched `tram.contract.agent.Agent` (Paper C §2.3, eq. C.6),
with a self-describing checkpoint (both member groups: trainable f and fixed prior p).

Acting: every member's Q on the batch in one forward pass over the member axis, then the
confidence criterion (`criterion.confident_actions`): argmax of the mean Q over the available
actions whose c_v is below `c_v_safe`, else a_safe. `c_v_safe = inf` is the agent without the
criterion. a_safe is the env's action index one past the learner's (`fallback_action`, default
the network's n_actions: Paper C's env numbers a_safe 2 + N = 6, `PaperCParams.fallback_action`).

Per finished episode it reports (`episode_values`): `fallback_used` (1 if a_safe was chosen at
least once: Fig. 7's "criterion violated"), `cv_mean` and `cv_max` (mean and max over the
episode's decisions of the chosen action's c_v). `record_steps` keeps every decision's c_v of
the chosen action with its episode index (training's Fig. 5 percentiles); `trace` keeps the
full per-step decision of environment 0 (Figs. 6 and 8).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tram.agents.checkpoint import load_checkpoint
from tram.agents.dqn.agent import _threads
from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.network import InputScaler
from tram.agents.ensemble.criterion import (
    DEFAULT_CV_MEAN_FLOOR,
    DEFAULT_CV_SAFE,
    Decision,
    confident_actions,
)
from tram.agents.grouped.rpf import (
    RandomizedPrior,
    RPFConfig,
    build_ensemble,
    ensemble_q,
)

CHECKPOINT_FORMAT = "tram.rpf/1"
EPISODE_VALUES = ("fallback_used", "cv_mean", "cv_max")


class RPFAgent:
    """Eq. C.6 over a batch of environments, from a K-member `RandomizedPrior`."""

    def __init__(
        self,
        network: RandomizedPrior,
        config: DQNConfig,
        rpf: RPFConfig,
        observation: str = "observed",
        name: str = "rpf",
        c_v_safe: float = DEFAULT_CV_SAFE,
        cv_mean_floor: float = DEFAULT_CV_MEAN_FLOOR,
        scaler: InputScaler | None = None,
        fallback_action: int | None = None,
        record_steps: bool = False,
        trace: bool = False,
    ):
        self.network = network  # may be the learner's online group: its mode is left alone
        self.config, self.rpf = config, rpf
        self.observation, self.name = observation, name
        self.c_v_safe = float(c_v_safe)
        self.cv_mean_floor = float(cv_mean_floor)
        if not self.cv_mean_floor > 0:
            raise ValueError(f"cv_mean_floor must be positive, got {cv_mean_floor}")
        self.scaler = scaler or InputScaler.identity(
            network.ego_dim, network.car_features, network.n_cars
        )
        self.fallback_action = (
            network.n_actions if fallback_action is None else int(fallback_action)
        )
        self.record_steps, self.trace = record_steps, trace
        self.step_cv: list[np.ndarray] = []  # record_steps: c_v of the chosen action per step
        self.step_episode: list[np.ndarray] = []  # ... and the episode index of each
        self.decisions: list[Decision] = []  # trace: every Decision (environment 0 is [.., 0])
        self._acc: dict[str, np.ndarray] | None = None
        #: what evaluation-time rules resolved to (c_v_safe = "auto": `calibration.py`)
        self.resolved_thresholds: dict[str, float] = {}

    # --- Q values --------------------------------------------------------------------------

    @torch.no_grad()
    def member_q(self, obs: np.ndarray) -> np.ndarray:
        """Every member's Q (K, E, A) as numpy, for raw observations (E, D)."""
        net = self.network
        with _threads(self.config.torch_threads):
            dev = next(net.parameters()).device
            x = torch.from_numpy(self.scaler(obs)).to(dev)
            was_training = net.training
            if was_training:
                net.eval()
            try:
                return ensemble_q(net, x, self.rpf.members).cpu().numpy()
            finally:
                if was_training:
                    net.train()

    def decide(self, obs: np.ndarray, info: dict[str, Any] | None) -> Decision:
        mask = (info or {}).get("action_mask") if self.config.q_masking else None
        return confident_actions(
            self.member_q(obs), mask, self.c_v_safe, self.fallback_action, self.cv_mean_floor
        )

    # --- the Agent protocol ------------------------------------------------------------------

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        new = np.asarray(new_episode, bool)
        if self._acc is None or len(self._acc["n"]) != len(new):
            E = len(new)
            self._acc = {
                "n": np.zeros(E),
                "cv_sum": np.zeros(E),
                "cv_max": np.zeros(E),
                "fallback": np.zeros(E, bool),
            }
        for arr in self._acc.values():
            arr[new] = False if arr.dtype == bool else 0.0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        d = self.decide(obs, info)
        if self._acc is None:
            self.reset(np.ones(len(d.action), bool), obs, info)
        acc = self._acc
        acc["n"] += 1
        acc["cv_sum"] += d.cv_chosen
        np.maximum(acc["cv_max"], d.cv_chosen, out=acc["cv_max"])
        acc["fallback"] |= d.fallback
        if self.record_steps:
            self.step_cv.append(d.cv_chosen.copy())
            idx = (info or {}).get("next_episode_index")
            self.step_episode.append(
                np.full(len(d.action), -1) if idx is None else np.asarray(idx).copy()
            )
        if self.trace:
            self.decisions.append(d)
        return d.action

    def episode_values(self, done: np.ndarray, info: dict[str, Any]) -> dict[str, np.ndarray]:
        """Values of the episodes that ended in this step (read before `reset`)."""
        acc = self._acc
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = acc["cv_sum"] / acc["n"]
        return {
            "fallback_used": acc["fallback"].astype(np.float64),
            "cv_mean": mean,
            "cv_max": acc["cv_max"].copy(),
        }

    def chosen_cv(self, n_episodes: int | None = None) -> np.ndarray:
        """The recorded c_v of the chosen action at every decision (of episodes < n_episodes,
        where the env reports episode indices), flat."""
        if not self.step_cv:
            return np.zeros(0)
        cv, ep = np.concatenate(self.step_cv), np.concatenate(self.step_episode)
        if n_episodes is not None:
            cv = cv[(ep < 0) | (ep < n_episodes)]
        return cv

    def metrics(self) -> list[tuple[int, str, float]]:
        """Run data for the metrics table (`tram.runner.jobs.run_eval`): with `record_steps`,
        the chosen action's c_v at every decision as ("cv_chosen", step = its episode index),
        the sample behind the out-of-distribution AUROC (`tram.report.auroc`)."""
        if not (self.record_steps and self.step_cv):
            return []
        cv, ep = np.concatenate(self.step_cv), np.concatenate(self.step_episode)
        return [(int(e), "cv_chosen", float(v)) for e, v in zip(ep.tolist(), cv.tolist())]

    def clear_steps(self) -> None:
        self.step_cv.clear()
        self.step_episode.clear()
        self.decisions.clear()

    # --- checkpoint ---------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        net = self.network
        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "name": self.name,
                "observation": self.observation,
                "config": self.config.to_dict(),
                "rpf": {
                    "members": self.rpf.members,
                    "prior_scale": self.rpf.prior_scale,
                    "p_add": self.rpf.p_add,
                },
                "scaler": self.scaler.to_dict(),
                "fallback_action": self.fallback_action,
                "layout": {
                    "ego_dim": net.ego_dim,
                    "n_cars": net.n_cars,
                    "car_features": net.car_features,
                    "n_actions": net.n_actions,
                },
                "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
            },
            Path(path),
        )

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu", **kwargs) -> RPFAgent:
        """An agent from a checkpoint; kwargs (c_v_safe, cv_mean_floor, trace, ...) as __init__."""
        ckpt = load_checkpoint(path, device)
        if ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
        config = DQNConfig.from_dict({**ckpt["config"], "device": device})
        rpf = RPFConfig(**ckpt["rpf"])
        lay = ckpt["layout"]
        net = build_ensemble(
            config, rpf, 0, lay["ego_dim"], lay["car_features"], lay["n_cars"], lay["n_actions"]
        )
        net.load_state_dict(ckpt["state_dict"])  # trainable and prior weights both
        net.eval()
        kwargs.setdefault("fallback_action", ckpt.get("fallback_action"))
        return cls(
            net.to(device),
            config,
            rpf,
            ckpt["observation"],
            ckpt["name"],
            scaler=InputScaler.from_dict(ckpt["scaler"]),
            **kwargs,
        )


def percentiles(cv: np.ndarray) -> dict[str, float]:
    """Fig. 5's statistics of the chosen action's c_v: mean and percentiles 1, 10, 50, 90, 99."""
    if cv.size == 0:
        return {
            name: math.nan for name in ("cv_mean", "cv_p01", "cv_p10", "cv_p50", "cv_p90", "cv_p99")
        }
    p = np.percentile(cv, [1, 10, 50, 90, 99])
    return {
        "cv_mean": float(cv.mean()),
        "cv_p01": float(p[0]),
        "cv_p10": float(p[1]),
        "cv_p50": float(p[2]),
        "cv_p90": float(p[3]),
        "cv_p99": float(p[4]),
    }
