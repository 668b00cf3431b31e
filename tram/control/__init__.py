"""Low-level controllers that turn a short-term goal into an acceleration request (Paper A
§3.2; Paper B §4.2 reuses them): pure functions of numpy arrays, no simulator imports. A layer
below `tram.sim` (import-linter's `layers` contract), so every simulator may drive its vehicles
with them.

Public API: SlidingModeParams, keep_speed (eq. A.1), sliding_mode (A.2), surface (A.3),
arbitrate (A.4), limit, keep_distance, stop_at, NO_REQUEST.
"""

from .sliding_mode import (
    NO_REQUEST,
    SlidingModeParams,
    arbitrate,
    keep_distance,
    keep_speed,
    limit,
    sliding_mode,
    stop_at,
    surface,
    switch,
)

__all__ = [
    "NO_REQUEST",
    "SlidingModeParams",
    "arbitrate",
    "keep_distance",
    "keep_speed",
    "limit",
    "sliding_mode",
    "stop_at",
    "surface",
    "switch",
]
