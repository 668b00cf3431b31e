"""The `train` table of the training family "rpf" (Ensemble RPF, Paper C Table 2).

One flat table, as experiments.toml writes it (`train.rpf = { members = 10, ... }`): the DQN
learner's keys (`DQNConfig`, Paper C's values from `paper_c_config`) less the epsilon-greedy
and dropout ones, which Algorithm 2 does not have, plus Algorithm 2's own (`RPFConfig`:
members K, prior_scale beta, p_add) and `drop_truncated` (§3.5: the last transition of a
timed-out episode is not stored). Every default is filled so run keys are canonical.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from tram.agents.dqn.config import DQNConfig, check_values
from tram.validation import check_field_types

#: DQNConfig keys Ensemble RPF has no use for: it explores by Thompson sampling (Alg. 2 l. 7).
UNUSED_DQN_KEYS = ("eps_start", "eps_end", "eps_decay_steps", "dropout")


@dataclass(frozen=True)
class LoopConfig:
    """Keys of the RPF training loop that are neither DQN's nor Algorithm 2's."""

    #: §3.5: drop the last transition of a timed-out episode (True), or store it as a
    #: truncation that bootstraps (False, what the DQN loop does)
    drop_truncated: bool = True

    def __post_init__(self) -> None:
        check_field_types(self)


def _rpf_defaults() -> dict[str, Any]:
    from tram.agents.grouped.rpf import RPFConfig

    return asdict(RPFConfig())


def paper_c_dqn_defaults() -> dict[str, Any]:
    """Paper C Table 2 and §3.4 as DQNConfig values, with Q-masking (§3.2) and the thesis's
    evaluation schedule (every 50,000 steps on 100 fixed test episodes, §4)."""
    from tram.agents.grouped.rpf import paper_c_config

    return paper_c_config(
        q_masking=True, eval_every=50_000, eval_episodes=100, eval_batch=100
    ).to_dict()


def defaults() -> dict[str, Any]:
    dqn = {k: v for k, v in paper_c_dqn_defaults().items() if k not in UNUSED_DQN_KEYS}
    return {**dqn, **_rpf_defaults(), **asdict(LoopConfig())}


def split(train: dict[str, Any]):
    """(DQNConfig, RPFConfig, LoopConfig) of a resolved or partial `train` table; an unknown
    key is a ValueError naming the valid ones."""
    from tram.agents.grouped.rpf import RPFConfig

    full = defaults()
    unknown = [k for k in train if k not in full]
    if unknown:
        raise ValueError(
            f"unknown rpf train key(s) {', '.join(map(repr, unknown))}; valid keys: "
            f"{', '.join(full)}"
        )
    merged = {**full, **train}
    rpf_keys = {f.name for f in fields(RPFConfig)}
    loop_keys = {f.name for f in fields(LoopConfig)}
    learner = {k: v for k, v in merged.items() if k not in rpf_keys | loop_keys}
    # types and ranges first, so a refused value's example is Paper C's value, not Paper D's
    check_values(learner, defaults=full)
    dqn = DQNConfig.from_dict({**paper_c_dqn_defaults(), **learner})
    rpf = RPFConfig(**{k: merged[k] for k in rpf_keys})
    loop = LoopConfig(**{k: merged[k] for k in loop_keys})
    return dqn, rpf, loop


def resolve(train: dict[str, Any]) -> dict[str, Any]:
    """The full, validated train table (canonical: every default filled)."""
    dqn, rpf, loop = split(train)
    out = {k: v for k, v in dqn.to_dict().items() if k not in UNUSED_DQN_KEYS}
    for k in ("ego_hidden", "car_hidden", "joint_hidden"):
        out[k] = list(out[k])  # as TOML and JSON write them: one key per config
    return {**out, **asdict(rpf), **asdict(loop)}
