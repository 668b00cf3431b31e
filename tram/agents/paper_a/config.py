"""Train tables of Paper A's agents: the DQN family's `DQNConfig` plus the Paper A knobs.

`PaperAConfig` is the `stg_dqn` kind's table (a DQN on a single observation with the network
of eqs. A.9-A.12, A.14), `DRQNConfig` the `stg_drqn` kind's (the same network with the LSTM
of eqs. A.13-A.14, trained on sequences). Both are `DQNConfig`s, so the family's learner,
trainer and profile overrides (`[profiles.X.train.dqn]`) take them as they are.

The thesis gives no hyperparameter table for Paper A: the defaults below that differ from
`DQNConfig`'s (batch 32, two shared car layers, dropout 0.2) are assumptions, each marked.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from tram.agents.dqn.config import DQNConfig
from tram.validation import example


@dataclass(frozen=True)
class PaperAConfig(DQNConfig):
    """`DQNConfig` with Paper A's network and ablation switches (§5, §6.3, §7)."""

    KIND = "stg_dqn"  # the agent kind of this table, for its messages (no annotation: no field)

    # --- inherited fields with Paper A defaults (assumptions: the paper gives no table) ---
    batch_size: int = 32  # mini-batch size (assumed: Mnih et al.'s 32; Lample & Chaplot's)
    # Paper D's 1e-4, 0.95 and a copy every 1,000 steps left the learners at the keep-speed
    # rule's level after 30k env steps; these learned (docs/results/paperA-quick.md)
    learning_rate: float = 5e-4  # Adam (assumed; measured against Paper D's 1e-4)
    gamma: float = 0.99  # per 0.2 s decision: a ~20 s horizon, an episode's length (assumed)
    target_update: int = 250  # gradient steps between hard target copies (assumed)
    car_hidden: tuple[int, ...] = (32, 32)  # widths of the shared car layers W1, W2 (A.9, A.10)
    ego_hidden: tuple[int, ...] = (16,)  # width of the ego layer W1^(ego) (A.11)
    joint_hidden: tuple[int, ...] = (64,)  # width of h^(3) (A.12), then any further tanh layers
    dropout: float = 0.2  # dropout after the sub-networks' layers (§5.3; rate assumed); 0 = off
    #: dropout after the joint layer h3 (A.12) too; off: with it there, next to the Q head, the
    #: DQN stayed at the keep-speed rule's level, without it learned (docs/results/paperA-quick.md)
    dropout_joint: bool = False
    # --- Paper A's switches ---
    #: shared per-car layers W1, W2 with per-car W_3i (eqs. A.9-A.12, Fig. 3); False: one fully
    #: connected network over the whole observation (the ablation of Fig. 7)
    shared: bool = True
    #: experience replay (§5.2); False: every mini-batch is drawn from the latest `batch_size`
    #: transitions only (replay_size is set to batch_size), the ablation of Fig. 4
    experience_replay: bool = True
    #: how many leading ego features join each car's input xi_i (eq. A.9; Paper A: the ego's
    #: p, v, a, delta, i.e. 4) while the rest feed the ego branch xi_5 (eq. A.11; Paper A: the
    #: predicted accelerations); -1: every ego feature feeds both (any car-set observation)
    car_ego_dim: int = -1

    def __post_init__(self) -> None:
        if not self.experience_replay:  # before the size checks: the memory is one batch
            object.__setattr__(self, "replay_size", self.batch_size)
        super().__post_init__()
        for name, only in (("car_reduce", "flatten"), ("empty_cars", "fill")):
            if getattr(self, name) != only:
                raise ValueError(
                    f"{name} must be {only!r} for Paper A's network (per-car weights W_3i of "
                    f"eq. A.12, absent cars fed as -1), got {getattr(self, name)!r}"
                )
        if not self.car_hidden:
            raise ValueError("car_hidden needs at least one width (the shared layer W1 of eq. A.9)")
        check_paper_a_ranges(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PaperAConfig:
        """A config from a plain dict; an unknown key is a one-line error naming the valid ones."""
        valid = [f.name for f in fields(cls)]
        for key in values:
            if key not in valid:
                raise ValueError(
                    f"unknown {cls.KIND} train key {key!r}; valid keys: {', '.join(valid)}"
                )
        return cls(**values)


@dataclass(frozen=True)
class DRQNConfig(PaperAConfig):
    """`PaperAConfig` with the recurrent layer (eq. A.13) and its sequence training (§5.4)."""

    KIND = "stg_drqn"

    #: transitions per training sequence: the first seq_len - 1 only build the LSTM's state,
    #: the loss is on the last (§5.4, after Lample & Chaplot); 1: no warm-up
    seq_len: int = 4
    lstm_hidden: int = 64  # width of the LSTM layer h^(4) (A.13; assumed)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.drop_truncated:
            raise ValueError(
                "drop_truncated must be false for stg_drqn: a sequence replay keeps every "
                "transition of each environment in order (e.g. drop_truncated = false, its default)"
            )


#: ranges of Paper A's integer fields, checked as DQNConfig checks its own (`check_ranges`)
RANGES = {
    "car_ego_dim": (lambda v: v >= -1, ">= -1 (-1: every ego feature in every car's input)"),
    "seq_len": (lambda v: v >= 1, ">= 1 (1: no warm-up steps)"),
    "lstm_hidden": (lambda v: v >= 1, ">= 1"),
}


def check_paper_a_ranges(config: PaperAConfig) -> None:
    for name, (ok, words) in RANGES.items():
        if hasattr(config, name) and not ok(getattr(config, name)):
            default = next(f.default for f in fields(config) if f.name == name)
            raise ValueError(
                f"{name} must be {words}, got {getattr(config, name)!r} ({example(name, default)})"
            )
