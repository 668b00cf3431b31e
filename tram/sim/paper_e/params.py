"""The shared part of Paper E's parameter dataclasses: from a mapping of overrides (unknown
keys refused, field types checked), to a dict of plain values, and replace."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from tram.validation import check_field_types


class TaskParams:
    """Mixin of a frozen params dataclass: a task of a family is its params."""

    def _check_types(self) -> None:
        check_field_types(self)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None):
        """Build from a mapping of overrides; unknown keys raise ValueError."""
        d = dict(d or {})
        valid = cls.field_names()
        for key in d:
            if key not in valid:
                raise ValueError(
                    f"unknown {cls.__name__} key {key!r}; valid keys: {', '.join(valid)}"
                )
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)  # type: ignore[call-overload]
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    def replace(self, **changes: Any):
        return self.from_dict({**self.to_dict(), **changes})


def check_discrete(actions: Any, num_envs: int, n: int) -> np.ndarray:
    """(E,) int actions in 0..n-1 (whole floats accepted), else ValueError."""
    a = np.asarray(actions)
    if a.shape != (num_envs,):
        raise ValueError(f"expected ({num_envs},) int actions, got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        if not (np.issubdtype(a.dtype, np.floating) and np.all(a == np.round(a))):
            raise ValueError(f"discrete actions must be whole numbers, got {a!r}")
    a = a.astype(np.int64)
    if a.size and (a.min() < 0 or a.max() >= n):
        raise ValueError(f"actions must be in 0..{n - 1}, got {a}")
    return a


def check_box(actions: Any, num_envs: int, m: int) -> np.ndarray:
    """(E, m) finite float actions, else ValueError."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != (num_envs, m):
        raise ValueError(f"expected ({num_envs}, {m}) float actions, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("actions must be finite")
    return a
