"""The trained DQN as a batched `tram.contract.agent.Agent`, with a self-describing checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from tram.agents.checkpoint import load_checkpoint
from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.network import (
    CarSetNet,
    FlatNet,
    InputScaler,
    build_flat_network,
    build_network,
)

CHECKPOINT_FORMAT = "tram.dqn/1"
#: "layout" of a checkpoint of a flat observation's FlatNet (a car-set one has none: the
#: checkpoints written before flat observations existed load as they are)
FLAT_FORM = "flat"


class DQNAgent:
    """Greedy (or epsilon-greedy) policy argmax_a Q(o, a) over a batch of environments (eq. D.4).

    `obs` passed to `act` / `q_values` is the raw simulator observation; the agent scales it with
    its `InputScaler` (saved in the checkpoint) before the network.
    """

    def __init__(
        self,
        network: CarSetNet | FlatNet,
        config: DQNConfig,
        observation: str = "observed",
        name: str | None = None,
        epsilon: float = 0.0,
        seed: int = 0,
        scaler: InputScaler | None = None,
    ):
        # Which variants exist is the env kind's to say (checked when experiments.toml loads).
        if not isinstance(observation, str) or not observation:
            raise ValueError(
                f"observation must name an env kind's observation variant, got {observation!r}"
            )
        self.network = network  # may be the learner's online network: its mode is left alone
        self.scaler = scaler or identity_scaler(network)
        self.config = config
        self.observation = observation
        self.name = name or ("oracle-dqn" if observation == "oracle" else "dqn")
        self.epsilon = float(epsilon)
        self.rng = np.random.default_rng(seed)

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """The DQN is memoryless: nothing to forget."""

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) as numpy (E, A), greedy mode (no dropout)."""
        net = self.network
        was_training = net.training
        with _threads(self.config.torch_threads):
            dev = next(net.parameters()).device
            x = torch.from_numpy(self.scaler(obs)).to(dev)
            if was_training:
                net.eval()
            try:
                return net(x).cpu().numpy()
            finally:
                if was_training:
                    net.train()

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        q = self.q_values(obs)
        mask = info.get("action_mask") if (self.config.q_masking and info) else None
        if mask is not None:
            q = np.where(np.asarray(mask, bool), q, -np.inf)
        actions = q.argmax(-1).astype(np.int64)
        if self.epsilon > 0:
            explore = self.rng.random(len(actions)) < self.epsilon
            scores = self.rng.random(q.shape)
            if mask is not None:
                scores = np.where(np.asarray(mask, bool), scores, -1.0)
            actions[explore] = scores[explore].argmax(-1)
        return actions

    # --- checkpoint ---------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """torch.save of a dict: config, observation layout, observation kind, weights."""
        net = self.network
        if isinstance(net, FlatNet):
            layout = {"form": FLAT_FORM, "obs_dim": net.obs_dim, "n_actions": net.n_actions}
        else:
            layout = {
                "ego_dim": net.ego_dim,
                "n_cars": net.n_cars,
                "car_features": net.car_features,
                "n_actions": net.n_actions,
            }
        torch.save(
            {
                "format": CHECKPOINT_FORMAT,
                "name": self.name,
                "observation": self.observation,
                "config": self.config.to_dict(),
                "scaler": self.scaler.to_dict(),
                "layout": layout,
                "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
            },
            Path(path),
        )

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu", epsilon: float = 0.0) -> DQNAgent:
        ckpt = load_checkpoint(path, device)
        if ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
        config = DQNConfig.from_dict({**ckpt["config"], "device": device})
        lay = ckpt["layout"]
        if lay.get("form") == FLAT_FORM:
            net = build_flat_network(config, lay["obs_dim"], lay["n_actions"])
        else:
            net = build_network(
                config, lay["ego_dim"], lay["car_features"], lay["n_cars"], lay["n_actions"]
            )
        net.load_state_dict(ckpt["state_dict"])
        net.eval()
        scaler = InputScaler.from_dict(ckpt["scaler"])
        return cls(
            net.to(device),
            config,
            ckpt["observation"],
            ckpt["name"],
            epsilon=epsilon,
            scaler=scaler,
        )


def identity_scaler(network: CarSetNet | FlatNet) -> InputScaler:
    """The scaler that leaves `network`'s observations as they are (float32)."""
    if isinstance(network, FlatNet):
        return InputScaler.identity(network.obs_dim, 0, 0)
    return InputScaler.identity(network.ego_dim, network.car_features, network.n_cars)


class _threads:
    """Temporarily set torch's intra-op thread count (acting on small batches is fastest on one)."""

    def __init__(self, n: int):
        self.n = n

    def __enter__(self):
        self.old = torch.get_num_threads()
        if self.n and self.n != self.old:
            torch.set_num_threads(self.n)

    def __exit__(self, *exc):
        if self.n and self.n != self.old:
            torch.set_num_threads(self.old)
