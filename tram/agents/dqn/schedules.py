"""Exploration schedules."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LinearSchedule:
    """Linear interpolation from `start` to `end` over `steps`, constant afterwards."""

    start: float
    end: float
    steps: int

    def __call__(self, t: int) -> float:
        if self.steps <= 0:
            return float(self.end)
        frac = min(max(t, 0) / self.steps, 1.0)
        return float(self.start + frac * (self.end - self.start))
