"""Paper A's trained agents as batched `tram.contract.agent.Agent`s, with their checkpoints.

`PaperADQNAgent` is `DQNAgent` (greedy on Q, Q-masking from info["action_mask"]) over the
Paper A network; `DRQNAgent` carries one LSTM state per environment of the batch: `act` steps
it, `reset(new_episode, ...)` zeroes the slots whose episode starts (the rollout calls it at
the start and after every step with the slots that finished), the others keep theirs.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import torch

from tram.agents.checkpoint import load_checkpoint
from tram.agents.dqn.agent import DQNAgent, _threads
from tram.agents.dqn.network import InputScaler
from tram.agents.paper_a.config import DRQNConfig, PaperAConfig
from tram.agents.paper_a.network import PaperANet, build_paper_a_network

CHECKPOINT_FORMAT = "tram.paper_a/1"


class PaperADQNAgent(DQNAgent):
    """argmax_a Q(o, a) of the Paper A network (`stg_dqn`), memoryless."""

    def __init__(
        self,
        network: PaperANet,
        config: PaperAConfig,
        observation: str = "observed",
        name: str | None = None,
        **kw: Any,
    ):
        super().__init__(network, config, observation, name or config.KIND, **kw)

    def save(self, path: str | Path) -> None:
        """torch.save of config, observation layout, variant, scaler and weights."""
        net = self.network
        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "kind": self.config.KIND,
                "name": self.name,
                "observation": self.observation,
                "config": self.config.to_dict(),
                "scaler": self.scaler.to_dict(),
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
    def load(cls, path: str | Path, device: str = "cpu", epsilon: float = 0.0) -> PaperADQNAgent:
        """The agent a checkpoint of `save` holds: a DRQNAgent for a stg_drqn checkpoint."""
        ckpt = load_checkpoint(path, device)
        if ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint (Paper A's agents)")
        recurrent = ckpt["kind"] == DRQNConfig.KIND
        config_type = DRQNConfig if recurrent else PaperAConfig
        config = config_type.from_dict({**ckpt["config"], "device": device})
        lay = ckpt["layout"]
        net = build_paper_a_network(config, SimpleNamespace(**lay), lay["n_actions"])
        net.load_state_dict(ckpt["state_dict"])
        net.eval()
        agent_type = DRQNAgent if recurrent else PaperADQNAgent
        return agent_type(
            net.to(device),
            config,
            ckpt["observation"],
            ckpt["name"],
            epsilon=epsilon,
            scaler=InputScaler.from_dict(ckpt["scaler"]),
        )


class DRQNAgent(PaperADQNAgent):
    """argmax_a Q(o_t, a | h_{t-1}) of the DRQN (`stg_drqn`), one LSTM state per environment."""

    def __init__(self, *args: Any, **kw: Any):
        super().__init__(*args, **kw)
        self.state = None  # (h, c), each (E, lstm_hidden); None until the first reset

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Zero the LSTM state of the slots where an episode starts; the others keep theirs
        (a batch of another size starts over at zero)."""
        new = np.asarray(new_episode, bool)
        if self.state is None or self.state[0].shape[0] != new.shape[0]:
            self.state = None  # every slot at zero (built on the first step)
            return
        if new.any():
            keep = torch.as_tensor(~new, device=self.state[0].device).unsqueeze(-1)
            self.state = tuple(s * keep for s in self.state)

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) (E, A) after each slot's state, which then moves one step on."""
        net = self.network
        was_training = net.training
        with _threads(self.config.torch_threads):
            dev = next(net.parameters()).device
            x = torch.from_numpy(self.scaler(obs)).to(dev)
            if was_training:
                net.eval()
            try:
                q, self.state = net.step(x, self.state)
                return q.cpu().numpy()
            finally:
                if was_training:
                    net.train()


def load(path: str | Path, device: str = "cpu") -> PaperADQNAgent:
    """The agent of a Paper A checkpoint (PaperADQNAgent or DRQNAgent)."""
    return PaperADQNAgent.load(path, device)
