"""Ensemble RPF (Paper C): the confidence criterion (eq. C.6), the trained agent and its
training loop (Algorithm 2). The ensemble machinery (member axis, randomized prior, bootstrap
replay) is `tram.agents.grouped`'s; this package adds acting, checkpoints and training.

Kept light: `import tram.agents.ensemble` loads numpy only; the agent and the loop import torch.
"""

from tram.agents.ensemble.criterion import (
    DEFAULT_CV_MEAN_FLOOR,
    DEFAULT_CV_SAFE,
    Decision,
    coefficient_of_variation,
    confident_actions,
)

__all__ = [
    "DEFAULT_CV_MEAN_FLOOR",
    "DEFAULT_CV_SAFE",
    "Decision",
    "coefficient_of_variation",
    "confident_actions",
]
