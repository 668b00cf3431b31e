"""Deep Q-learning agents of Papers A-D: one double-DQN learner whose options (dueling head,
Q-masking, Huber loss, dropout, pooling over cars) cover the variants used in the thesis.

Oracle DQN = `train(..., observation="oracle")`; DQN without intention = `observation="observed"`.
"""

from tram.agents.dqn.agent import DQNAgent
from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.learner import DQNLearner, masked_argmax, td_targets
from tram.agents.dqn.network import (
    MLP,
    CarPool,
    CarSetNet,
    Dense,
    DepthMean,
    EgoEncoder,
    InputScaler,
    QHead,
    SharedCarEncoder,
    build_network,
)
from tram.agents.dqn.replay import ReplayBatch, ReplayBuffer
from tram.agents.dqn.schedules import LinearSchedule

__all__ = [
    "CarPool",
    "CarSetNet",
    "DQNAgent",
    "DQNConfig",
    "DQNLearner",
    "DepthMean",
    "Dense",
    "EgoEncoder",
    "InputScaler",
    "MLP",
    "TrainResult",
    "train",
    "LinearSchedule",
    "QHead",
    "ReplayBatch",
    "ReplayBuffer",
    "SharedCarEncoder",
    "build_network",
    "masked_argmax",
    "td_targets",
]


def __getattr__(
    name: str,
):  # train imports the simulator lazily; keep `import tram.agents.dqn` light
    if name in ("train", "TrainResult"):
        from tram.agents.dqn import train as _train

        return getattr(_train, name)
    raise AttributeError(name)
