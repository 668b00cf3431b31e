"""The base class of the simulators' batched states (copy, take, masked select)."""

from __future__ import annotations

import dataclasses

import numpy as np


class ArrayState:
    """Methods shared by the batched states of every simulator: a dataclass whose fields are
    numpy arrays with leading batch axis E (Paper D's SimState, Paper C's PaperCState)."""

    def copy(self):
        return type(self)(**{k: v.copy() for k, v in self.as_dict().items()})

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def replace(self, **changes: np.ndarray):
        return dataclasses.replace(self, **changes)

    def take(self, idx: np.ndarray):
        """The sub-batch of environments `idx` (copies)."""
        return type(self)(**{k: a[idx] for k, a in self.as_dict().items()})

    def select(self, mask: np.ndarray, other):
        """Elementwise `self` where mask (E,) else `other` (masked select)."""
        out = {}
        for k, a in self.as_dict().items():
            m = mask if a.ndim == 1 else mask[:, None]
            out[k] = np.where(m, a, getattr(other, k))
        return type(self)(**out)
