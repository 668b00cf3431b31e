"""Hyperparameters of the deep Q-learning agent (Paper D, Table 2, unless a field says otherwise)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from tram.validation import check_field_types, check_types, example

CAR_REDUCE = ("flatten", "max", "mean")
EMPTY_CARS = ("fill", "mask")


@dataclass(frozen=True)
class DQNConfig:
    """Every knob of the DQN family; defaults reproduce Paper D (double DQN, Table 2)."""

    # --- optimisation (Paper D Table 2) ---
    batch_size: int = 128  # mini-batch size B (Table 2)
    learning_rate: float = 1e-4  # Adam learning rate lr (Table 2)
    gamma: float = 0.95  # discount factor (Table 2)
    replay_size: int = 20_000  # replay memory size E_replay, transitions (Table 2)
    target_update: int = (
        1_000  # N_update: hard copy online -> target every this many grad steps (Table 2)
    )
    double: bool = (
        True  # double Q-learning target (Algorithm 5, eq. D.22); False = max target of eq. D.6
    )
    huber: bool = False  # Huber loss (Paper C) instead of the squared TD error of eq. D.6
    huber_delta: float = 10.0  # Huber threshold delta (Paper C Table 2)
    max_grad_norm: float = (
        0.0  # clip the global gradient norm to this value; 0 disables (papers: none)
    )
    # --- exploration (not in Paper D; schedule shape of Paper C Table 2, shortened) ---
    eps_start: float = 1.0  # initial epsilon of the epsilon-greedy policy (Paper C)
    eps_end: float = 0.05  # final epsilon (Paper C)
    eps_decay_steps: int = 100_000  # env steps over which epsilon decays linearly to eps_end
    # --- network (Fig. 2; layer widths of Paper C Sect. 3.4) ---
    ego_hidden: tuple[int, ...] = (16,)  # widths of the ego fully connected layers
    car_hidden: tuple[int, ...] = (32,)  # filters of the shared per-car convolution(s), kernel 1
    joint_hidden: tuple[int, ...] = (
        64,
    )  # widths of the fully connected layers after concatenation
    car_reduce: str = (
        "flatten"  # how car slots are joined: "flatten" (Fig. 2 CONCAT), "max" or "mean"
    )
    empty_cars: str = (
        "fill"  # absent car slots: "fill" = fed as -1 (papers) or "mask" = encoding ignored
    )
    dueling: bool = False  # dueling head V(s) + A(s,a) - mean A (Paper C)
    dropout: float = 0.0  # dropout probability after every hidden layer (Paper A); 0 disables
    q_masking: bool = (
        False  # Q-masking (Paper B): info["action_mask"] actions get -inf before argmax
    )
    normalize: bool = True  # scale inputs to about [-1, 1] by the scenario's ranges (Papers B, C)
    # --- training loop ---
    num_envs: int = (
        16  # environments stepped in lockstep; each batch step adds num_envs transitions
    )
    train_every: int = 1  # batch env steps between learning phases
    grad_steps_per_env_step: float = 1.0  # gradient steps per collected transition (Algorithm 5: 1)
    learning_starts: int = (
        2_000  # env steps collected (random-ish, eps ~ 1) before the first update
    )
    eval_every: int = 50_000  # env steps between greedy evaluations (Paper C: every 50,000 steps)
    eval_episodes: int = 200  # fixed evaluation episodes per evaluation
    eval_seed: int = 2_000_003  # seed of the fixed evaluation episodes (same for every run)
    eval_batch: int = 200  # environments stepped in lockstep during evaluation
    device: str = "cpu"  # torch device
    torch_threads: int = 1  # torch.set_num_threads during training / acting
    #: Paper C §3.5: a timed-out episode's last transition is not stored (True); Paper D stores
    #: it as a truncation that bootstraps (False). Single-seed trainings only.
    drop_truncated: bool = False

    def __post_init__(self) -> None:
        # types first (a TOML table's `learning_rate = "fast"`), sizes integers exactly: a
        # replay of 2e4 transitions would fail only once training allocates it
        check_field_types(self, exact_ints=True)
        for name in ("ego_hidden", "car_hidden", "joint_hidden"):
            object.__setattr__(self, name, tuple(int(w) for w in getattr(self, name)))
        if self.car_reduce not in CAR_REDUCE:
            raise ValueError(f"car_reduce must be one of {CAR_REDUCE}, got {self.car_reduce!r}")
        if self.empty_cars not in EMPTY_CARS:
            raise ValueError(f"empty_cars must be one of {EMPTY_CARS}, got {self.empty_cars!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.batch_size < 1 or self.replay_size < 1 or self.num_envs < 1 or self.train_every < 1:
            raise ValueError("batch_size, replay_size, num_envs and train_every must be >= 1")
        if self.target_update < 1:
            raise ValueError("target_update must be >= 1")
        check_ranges({f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> DQNConfig:
        """Build a config from a plain dict; unknown keys are an error naming the valid ones."""
        valid = [f.name for f in fields(cls)]
        for key in values:
            if key not in valid:
                raise ValueError(f"unknown DQNConfig key {key!r}; valid keys: {', '.join(valid)}")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        for name in _OMIT_AT_DEFAULT:  # keys of configs that leave them at default unchanged
            if out[name] == _DEFAULTS[name]:
                del out[name]
        return out


def _positive(v: float) -> bool:
    return 0 < v < math.inf


def _unit(v: float) -> bool:
    return 0 <= v <= 1


#: Ranges of the numeric fields the checks above leave open, so a training table's
#: `gamma = 7.0` or `learning_starts = -256` is refused when experiments.toml loads, not
#: trained silently (NaN is in no range). gamma = 1 (undiscounted) is allowed: the episodes
#: are finite (docs/assumptions.md, "Training tables"). 0 is allowed where it means
#: something: learning_starts = 0 learns from the first batch, eps_decay_steps = 0 holds
#: eps_end from the start (LinearSchedule), max_grad_norm = 0 disables clipping. eval_every
#: = 0 would evaluate after every batch step, so evaluations need eval_every >= 1.
RANGES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learning_rate": (_positive, "a finite number > 0"),
    "gamma": (_unit, "in [0, 1]"),
    "huber_delta": (_positive, "a finite number > 0"),
    "max_grad_norm": (lambda v: v >= 0, ">= 0 (0 disables clipping)"),
    "eps_start": (_unit, "in [0, 1] (a probability)"),
    "eps_end": (_unit, "in [0, 1] (a probability)"),
    "eps_decay_steps": (lambda v: v >= 0, ">= 0 (0: eps_end from the start)"),
    "grad_steps_per_env_step": (_positive, "a finite number > 0"),
    "learning_starts": (lambda v: v >= 0, ">= 0"),
    "eval_every": (lambda v: v >= 1, ">= 1"),
    "eval_episodes": (lambda v: v >= 1, ">= 1"),
    "eval_seed": (lambda v: v >= 0, ">= 0"),
    "eval_batch": (lambda v: v >= 1, ">= 1"),
    "torch_threads": (lambda v: v >= 1, ">= 1"),
    "ego_hidden": (lambda ws: all(w >= 1 for w in ws), "a list of widths >= 1"),
    "car_hidden": (lambda ws: all(w >= 1 for w in ws), "a list of widths >= 1"),
    "joint_hidden": (lambda ws: all(w >= 1 for w in ws), "a list of widths >= 1"),
}


def check_ranges(values: Mapping[str, Any], defaults: Mapping[str, Any] | None = None) -> None:
    """ValueError naming the first of `values` (DQNConfig keys of the right types) outside its
    range, the range and a valid value (`defaults`: the table's own defaults, else DQNConfig's)."""
    for name, (ok, words) in RANGES.items():
        if name in values and not ok(values[name]):
            value = values[name]
            shown = list(value) if isinstance(value, tuple) else value  # as TOML writes it
            default = (defaults or _DEFAULTS)[name]
            raise ValueError(f"{name} must be {words}, got {shown!r} ({example(name, default)})")


def check_values(values: Mapping[str, Any], defaults: Mapping[str, Any]) -> None:
    """Types and ranges of DQNConfig keys in a table whose defaults are not DQNConfig's (rpf's
    Paper C values), so every message's example is the table's own default."""
    check_types(DQNConfig, values, defaults=defaults, exact_ints=True)
    check_ranges(values, defaults)


#: Fields added after run keys existed: left out of `to_dict()` (hence of run keys) at their
#: default, so every config that does not set them keeps its key.
_OMIT_AT_DEFAULT = ("drop_truncated",)
_DEFAULTS = {f.name: f.default for f in fields(DQNConfig)}
