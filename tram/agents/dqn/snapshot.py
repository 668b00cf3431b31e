"""Resumable training: the whole state of a training loop, saved at an interval.

A snapshot holds what the loop needs to go on as if it had not stopped: the networks, the
optimiser, the replay buffer's filled part, every random stream, the step counters and the
learning curve so far. Episodes running at the moment of the snapshot are not kept: the resumed
loop starts fresh episodes where the counters say the next ones begin, so at most the work since
the last snapshot is done again. Written atomically (a whole file or none).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch


@dataclass(frozen=True)
class Snapshot:
    path: Path
    every: int  # env steps between snapshots

    def load(self, identity: dict[str, Any]) -> dict[str, Any] | None:
        """The saved state if there is one for this very training (`identity`), else None.

        A snapshot that does not load (truncated by a full disk, damaged) is set aside as
        `<name>.corrupt` with a warning, and the training starts over: failing the job
        would fail it again at every retry.
        """
        if not self.path.exists():
            return None
        try:
            state = torch.load(self.path, map_location="cpu", weights_only=False)
            if not isinstance(state, dict):
                raise ValueError(f"holds a {type(state).__name__}, not a training state")
        except Exception as exc:  # noqa: BLE001 - whatever torch raises for a bad file
            aside = self.path.with_name(self.path.name + ".corrupt")
            os.replace(self.path, aside)
            warnings.warn(
                f"training snapshot {self.path} does not load ({type(exc).__name__}: "
                f"{str(exc).strip()[:200]}); set aside as {aside.name}, training starts over",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        return state if state.get("identity") == identity else None

    def save(self, identity: dict[str, Any], state: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        torch.save({"identity": identity, **state}, tmp)
        os.replace(tmp, self.path)

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
