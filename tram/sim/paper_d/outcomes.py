"""Episode outcomes of the Paper D intersection (sections 3.1 and 4.2).

The generic layers see these only through the env kind's `OutcomeSpec`
(tram/sim/paper_d/kind.py)."""

from __future__ import annotations

from enum import IntEnum


class Outcome(IntEnum):
    """Terminal outcome codes; NONE while an episode runs. `label` gives the report name."""

    NONE = 0
    GOAL = 1
    COLLISION = 2
    SAFE_STOP = 3
    DEADLOCK = 4
    TIMEOUT = 5  # truncation at the time limit (not a terminal state of the thesis)

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> Outcome:
        return cls[label.upper()]


#: Outcomes that end an episode as a terminal state (not truncation).
TERMINAL = (Outcome.GOAL, Outcome.COLLISION, Outcome.SAFE_STOP, Outcome.DEADLOCK)
#: "Success" outcomes whose episode time is the success time (section 5).
SUCCESS = (Outcome.GOAL, Outcome.SAFE_STOP)
#: Column order of the thesis's outcome tables (Paper D Tables 3 and 4).
TABLE_ORDER = (
    Outcome.GOAL,
    Outcome.SAFE_STOP,
    Outcome.COLLISION,
    Outcome.DEADLOCK,
    Outcome.TIMEOUT,
)
LABELS = {int(o): o.label for o in Outcome}
