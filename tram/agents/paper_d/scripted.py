"""Scripted baselines for the Paper D intersection (numpy only, batched).

All act on the noisy observation of eq. D.12 laid out by `tram.sim.ObservationLayout`.
Actions: 0 = take way, 1 = yield (section 3.1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tram.sim.layout import ObservationLayout, split_observation

TAKE_WAY, YIELD = 0, 1


class _Scripted:
    name = "scripted"
    observation = "observed"

    def __init__(self, layout: ObservationLayout, **params: Any) -> None:
        if params:
            raise TypeError(f"{type(self).__name__} takes no parameters, got {sorted(params)}")
        self.layout = layout

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Stateless: nothing to forget."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


class AlwaysTakeWay(_Scripted):
    """Always action 0: drive at the free-road acceleration (D.10)."""

    name = "always_take_way"

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return np.full(np.asarray(obs).shape[0], TAKE_WAY, dtype=np.int64)


class AlwaysYield(_Scripted):
    """Always action 1: stop before the intersection (D.9 against the stop line)."""

    name = "always_yield"

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return np.full(np.asarray(obs).shape[0], YIELD, dtype=np.int64)


class TimeGapRule(_Scripted):
    """Take way only if no observed car's arrival window at the conflict zone overlaps ego's.

    Constant-velocity predictions from the observation: a vehicle at distance p (front bumper
    to the near edge of the zone) with speed v occupies the zone during
    [p / v, (p + lane_width + car_length) / v]. Ego's window uses max(v_ego, ego_v_min) and
    is widened by `margin` seconds on both sides. A car with (observed) speed below
    `car_v_min` that is not yet in the zone is predicted never to arrive. Once ego's front has
    entered the zone it keeps taking way (stopping there would only block the crossing).
    """

    name = "time_gap_rule"

    def __init__(
        self,
        layout: ObservationLayout,
        margin: float = 1.5,
        lane_width: float = 3.5,
        car_length: float = 4.0,
        ego_v_min: float = 1.0,
        car_v_min: float = 0.1,
    ) -> None:
        if layout.car_names[:2] != ("p_hat", "v_hat") and layout.car_names[:2] != ("p", "v"):
            raise ValueError("TimeGapRule needs car features (p, v) first")
        self.layout = layout
        self.margin = float(margin)
        self.zone = float(lane_width + car_length)
        self.ego_v_min = float(ego_v_min)
        self.car_v_min = float(car_v_min)
        self.name = f"time_gap_rule(margin={self.margin:g})"

    def windows(self, obs: np.ndarray):
        """Ego window (E,) x2 and car windows (E, N) x2 plus the car mask, in seconds."""
        ego, cars = split_observation(np.asarray(obs, dtype=np.float64), self.layout)
        p_int, v_ego = ego[:, 1], np.maximum(ego[:, 2], self.ego_v_min)
        e_in = p_int / v_ego - self.margin
        e_out = (p_int + self.zone) / v_ego + self.margin
        p, v = cars[..., 0], cars[..., 1]
        present = ~((p == -1.0) & (v == -1.0))
        slow = v < self.car_v_min
        v_safe = np.where(slow, 1.0, v)
        c_in = np.where(p <= 0.0, 0.0, p / v_safe)
        c_out = (p + self.zone) / v_safe
        never = slow & (p > 0.0)  # stands before the zone: predicted not to arrive
        inside = (p <= 0.0) & (p > -self.zone)
        c_in = np.where(never, np.inf, c_in)
        c_out = np.where(never, np.inf, np.where(inside & slow, np.inf, c_out))
        cleared = p <= -self.zone  # already through the zone
        present = present & ~cleared
        return e_in, e_out, c_in, c_out, present

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        e_in, e_out, c_in, c_out, present = self.windows(obs)
        overlap = present & (c_in < e_out[:, None]) & (c_out > e_in[:, None])
        ego, _ = split_observation(np.asarray(obs), self.layout)
        committed = ego[:, 1] <= 0.0
        return np.where(overlap.any(axis=1) & ~committed, YIELD, TAKE_WAY).astype(np.int64)
