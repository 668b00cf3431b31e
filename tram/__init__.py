"""tram: learning when to drive in uncertain intersection scenarios.

Reproduces T. F. Tram, *Learning When To Drive in Uncertain Scenarios* (Chalmers 2024).
Package layout mirrors the architecture: sim (environments), agents (policies and learners),
belief (particle filters), control (low-level controllers), transfer (Paper E), runner
(sweep planning and execution), store (results database), report (tables and figures).
"""

__version__ = "0.1.0"
