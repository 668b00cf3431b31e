"""Deep Q-learning agents of Papers A-D: one double-DQN learner whose options (dueling head,
Q-masking, Huber loss, dropout, pooling over cars) cover the variants used in the thesis.

Oracle DQN = `train(..., observation="oracle")`; DQN without intention = `observation="observed"`.

Names load on first use: registering the `dqn` kind (tram.agents.dqn.kinds, imported with every
plug-in's agent modules) imports neither torch nor a simulator, so a numpy-only paper's workers
stay free of both.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "DQNAgent": "agent",
    "DQNConfig": "config",
    "DQNLearner": "learner",
    "masked_argmax": "learner",
    "td_targets": "learner",
    "MLP": "network",
    "CarPool": "network",
    "CarSetNet": "network",
    "Dense": "network",
    "DepthMean": "network",
    "EgoEncoder": "network",
    "FlatNet": "network",
    "InputScaler": "network",
    "QHead": "network",
    "SharedCarEncoder": "network",
    "build_flat_network": "network",
    "build_network": "network",
    "ReplayBatch": "replay",
    "ReplayBuffer": "replay",
    "LinearSchedule": "schedules",
    "TrainResult": "train",
    "train": "train",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        if name != "train":  # the function `train` would shadow the submodule tram.agents.dqn.train
            globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
