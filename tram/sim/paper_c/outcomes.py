"""Episode outcomes of the Paper C intersection (Sects. 3.2 and 3.5).

The codes of goal, collision and timeout are those of Paper D's simulator, so a layer that
reads codes sees the same meaning in both; the env kind's OutcomeSpec (kind.py) is built from
this enum and is the only place the labels are spelled.
"""

from __future__ import annotations

from enum import IntEnum


class PaperCOutcome(IntEnum):
    """Outcome codes; NONE while an episode runs. `label` gives the report name."""

    NONE = 0
    GOAL = 1  # ego's front 10 m past the last crossing point (Sect. 3.1), reward +1
    COLLISION = 2  # ego and a car in the same conflict zone at once, reward -1
    TIMEOUT = 5  # tau_max reached: a truncation, not a state of the MDP (Sect. 3.5)

    @property
    def label(self) -> str:
        return self.name.lower()


#: Outcomes that end an episode as a terminal state; TIMEOUT is a truncation.
TERMINAL = (PaperCOutcome.GOAL, PaperCOutcome.COLLISION)
#: Outcomes whose episode time is a success time.
SUCCESS = (PaperCOutcome.GOAL,)
LABELS = {int(o): o.label for o in PaperCOutcome if o != PaperCOutcome.NONE}
