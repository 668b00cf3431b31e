"""tram: learning when to drive in uncertain intersection scenarios.

Reproduces T. F. Tram, *Learning When To Drive in Uncertain Scenarios* (Chalmers 2024).
Package layout mirrors the architecture: sim (environments), agents (policies and learners),
belief (particle filters), control (low-level controllers), transfer (Paper E), runner
(sweep planning and execution), store (results database), report (tables and figures).
"""

from tram.sim.registration import register as _register

__version__ = "0.1.0"

# Every gymnasium id, so `import tram; gymnasium.make("tram/PaperD-Intersection-v0")` and
# `gymnasium.make("tram:tram/...")` work. Cheap: gymnasium and the registration table only.
_register()
