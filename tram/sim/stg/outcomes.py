"""Episode outcomes of the STG intersection (Paper A §6.1: success, collision, timeout).

The codes of collision and timeout are those of Paper C's and Paper D's simulators, so a layer
that reads codes sees the same meaning; the env kind's OutcomeSpec (kind.py) is built from this
enum and is the only place the labels are spelled.
"""

from __future__ import annotations

from enum import IntEnum


class STGOutcome(IntEnum):
    """Outcome codes; NONE while an episode runs. `label` gives the report name."""

    NONE = 0
    SUCCESS = 1  # ego's centre goal_distance past the last crossing point: 1 - tau / tau_m
    COLLISION = 2  # ego and a car overlap at a crossing: -2
    TIMEOUT = 5  # tau_m reached: a truncation, -0.1 (Paper A §6.2)

    @property
    def label(self) -> str:
        return self.name.lower()


#: Outcomes that end an episode as a terminal state; TIMEOUT is a truncation.
TERMINAL = (STGOutcome.SUCCESS, STGOutcome.COLLISION)
#: Outcomes whose episode time is a success time.
SUCCESS = (STGOutcome.SUCCESS,)
