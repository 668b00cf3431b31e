"""Geometry of the single and bidirectional crossings (Paper C, Sect. 3.1, Fig. 1).

Ego drives left to right. Lane 0 comes from the top and is crossed first, lane 1 (present in
the bidirectional crossing only) comes from the bottom and is crossed second (right-hand
traffic). Each lane meets ego's path in a conflict zone `lane_width` long along both paths; the
zones are adjacent along ego's path. All positions are front-bumper distances to the near edge
of a zone (positive before it), see params.py.
"""

from __future__ import annotations

import numpy as np

from .params import PaperCParams


def zone_offset(lane: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """Distance along ego's path from the start of lane 0's zone to the start of `lane`'s."""
    return lane * prm.lane_width


def ego_to_zone(ego_p: np.ndarray, lane: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """p_e^{s,j}: ego's distance to the start of the zone of each car's lane, (E, C)."""
    return ego_p[:, None] + zone_offset(lane, prm)


def to_crossing_point(p_start: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """p^c from p^s: the crossing point is the zone's centre."""
    return p_start + 0.5 * prm.lane_width


def goal_position(bidir: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """Ego position of the goal: front `goal_distance` past the last crossing point, (E,)."""
    last = np.where(bidir, prm.lane_width, 0.0)
    return -(last + 0.5 * prm.lane_width + prm.goal_distance)


def give_way_distance(ego_p: np.ndarray, bidir: np.ndarray, prm: PaperCParams) -> np.ndarray:
    """Target distance of 'give way' (Sect. 3.2): to the start of the next zone ahead of ego's
    front ("next"), or of the first zone ("first"); floored at gap_eps once ego is past it."""
    d = ego_p
    if prm.give_way_zone == "next":
        second = ego_p + prm.lane_width
        d = np.where((ego_p <= 0.0) & bidir, second, ego_p)
    return np.maximum(d, prm.gap_eps)


def road_end(prm: PaperCParams) -> float:
    """Car position at which it reaches the end of its road and is moved back."""
    return -(prm.road_exit + 0.5 * prm.lane_width)


def entry_position(prm: PaperCParams) -> float:
    """Car position at which a moved-back car re-enters its road."""
    return prm.entry_distance - 0.5 * prm.lane_width
