"""Reference implementation of the Paper C simulator: one Python object per environment,
loops over vehicles, scalar arithmetic.

It implements the same step as the vectorised simulator (same parameters, same counter-RNG
draws, same order of floating-point operations) in the most direct way, and serves as (a) the
baseline of bench/bench_env_c.py and (b) the oracle of the equivalence test. Nothing here is
vectorised.
"""

from __future__ import annotations

import math

import numpy as np

from tram.sim import rng
from tram.sim.reference_idm import (
    idm_free,
    idm_interaction,
    lead_car,
    lead_interaction,
    zone_interval,
)
from tram.sim.reference_loop import ReferenceLoop, ScalarEnv

from . import streams
from .outcomes import PaperCOutcome
from .params import PaperCParams


class RefCar:
    __slots__ = ("a", "alive", "gen", "lane", "p", "pend_stop", "stop", "v", "vdes")

    def __init__(self) -> None:
        self.alive, self.lane, self.p, self.v, self.a, self.vdes = False, 0, 1e3, 0.0, 0.0, 1.0
        self.stop, self.gen, self.pend_stop = False, 0, False


def _clip1(x: float) -> float:
    return min(max(x, -1.0), 1.0)


class PaperCRefEnv(ScalarEnv):
    """One Paper C environment, scalar code."""

    car_type = RefCar
    slots = "n_obs_cars"
    prm: PaperCParams

    # --- reset ----------------------------------------------------------------------------
    def reset(self, episode: int) -> None:
        prm, u, W = self.prm, self._u, self.prm.lane_width
        self.ep, self.key = episode, rng.episode_key_scalar(self.seed, episode)
        C = prm.n_obs_cars
        self.bidir = u(streams.T_C_SCENARIO, 0, 0) < prm.p_bidirectional
        span_n = prm.n_cars_max - prm.n_cars_min + 1
        n_cars = prm.n_cars_min + min(int(u(streams.T_C_NCARS, 0, 0) * span_n), span_n - 1)
        lanes = [
            int(self.bidir and u(streams.T_C_LANE, j, 0) < prm.p_lane_bottom) for j in range(C)
        ]
        us = [u(streams.T_C_CAR_P, j, 0) for j in range(C)]
        spacing = prm.car_length + prm.d0
        rows = []
        for j in range(n_cars):
            mates = [k for k in range(n_cars) if lanes[k] == lanes[j]]
            rank = sum(1 for k in mates if us[k] < us[j] or (us[k] == us[j] and k < j))
            span = (prm.car_p_max - prm.car_p_min) - (len(mates) - 1) * spacing
            p_c = prm.car_p_min + us[j] * span + rank * spacing
            if prm.ood_speed is None:
                dv = prm.v_desired_max - prm.v_desired_min
                vdes = prm.v_desired_min + dv * u(streams.T_C_VDES, j, 0)
            else:
                vdes = prm.ood_speed
            rows.append((p_c, j, lanes[j], vdes, u(streams.T_C_STOP, j, 0) < prm.p_stop))
        rows.sort(key=lambda r: (r[0], r[1]))
        for j, car in enumerate(self.cars):
            car.__init__()
            if j < n_cars:
                p_c, _, lane, vdes, stop = rows[j]
                car.alive, car.lane, car.p, car.stop = True, lane, p_c - 0.5 * W, stop
                car.v = car.vdes = vdes
            car.pend_stop = self._pending_stop(j, car)
        ego_pc = prm.ego_p_min + (prm.ego_p_max - prm.ego_p_min) * u(streams.T_C_EGO_P, 0, 0)
        self.ego_p, self.ego_v, self.ego_a = ego_pc - 0.5 * W, prm.ego_v0, 0.0
        self.substep = self.steps = self.fallback_steps = 0
        self.ret = 0.0

    def _pending_stop(self, j: int, car: RefCar) -> bool:
        if not self.prm.redraw_stop_on_respawn:
            return car.stop
        return self._u(streams.T_C_STOP, j, car.gen + 1) < self.prm.p_stop

    # --- dynamics -------------------------------------------------------------------------
    def _car_acc(self, i: int) -> float:
        prm, car = self.prm, self.cars[i]
        lead = lead_car(self.cars, i, lambda other: other.lane == car.lane)
        a_free = idm_free(car.v, car.vdes, prm.idm_a, prm.delta)
        a_lead = lead_interaction(car, lead, prm.idm_a, prm.idm_b, prm)
        a_int = a_lead
        if car.stop and car.p > 0.0:
            a_line = idm_interaction(
                car.v, car.v, max(car.p, prm.gap_eps), prm.idm_a, prm.idm_b, prm.d0, prm.T_gap
            )
            a_int = min(a_line, a_lead)
        return max(a_free + a_int, -prm.b_max)

    def _ego_acc(self, action: int, target: RefCar | None) -> float:
        prm, W = self.prm, self.prm.lane_width
        safe = action == prm.fallback_action
        a = idm_free(self.ego_v, prm.ego_v_desired, prm.idm_a, prm.delta)
        if target is not None:
            d = self.ego_p + target.lane * W - target.p
            if d < 0.0:
                d = prm.follow_time_gap * self.ego_v
            d = max(d, prm.gap_eps)
            a = a + idm_interaction(
                self.ego_v, self.ego_v - target.v, d, prm.idm_a, prm.idm_b, prm.d0, prm.T_gap
            )
        elif action == 1 or safe:
            d = self.ego_p
            if prm.give_way_zone == "next" and self.ego_p <= 0.0 and self.bidir:
                d = self.ego_p + W
            d = max(d, prm.gap_eps)
            a = a + idm_interaction(
                self.ego_v, self.ego_v - 0.0, d, prm.idm_a, prm.idm_b, prm.d0, prm.T_gap
            )
        lim = prm.a_max_fallback if safe else prm.a_max
        a = min(max(a, -lim), lim)
        if safe:
            return a
        dj = prm.j_max * prm.dt_physics
        return min(max(a, self.ego_a - dj), self.ego_a + dj)

    def physics_step(self, action: int, target: RefCar | None) -> tuple[int, float]:
        prm, dt, W, ex = self.prm, self.prm.dt_physics, self.prm.lane_width, self.prm.zone_exit
        accs = [self._car_acc(i) if c.alive else 0.0 for i, c in enumerate(self.cars)]
        a_e = self._ego_acc(action, target)
        ev1 = max(self.ego_v + a_e * dt, 0.0)
        ep1 = self.ego_p - 0.5 * (self.ego_v + ev1) * dt
        hit = False
        new = []
        for car, a in zip(self.cars, accs):
            if not car.alive:
                new.append((car.p, car.v))
                continue
            v1 = max(car.v + a * dt, 0.0)
            p1 = car.p - 0.5 * (car.v + v1) * dt
            off = car.lane * W
            elo, ehi = zone_interval(self.ego_p + off, ep1 + off, ex)
            clo, chi = zone_interval(car.p, p1, ex)
            hit = hit or max(clo, elo) < min(chi, ehi)
            new.append((p1, v1))
        end, entry = -(prm.road_exit + 0.5 * W), prm.entry_distance - 0.5 * W
        for j, (car, a) in enumerate(zip(self.cars, accs)):
            if not car.alive:
                continue
            p1, car.v, car.a = new[j][0], new[j][1], a
            if p1 <= end:
                mates = [
                    new[k][0]
                    for k, o in enumerate(self.cars)
                    if k != j and o.alive and o.lane == car.lane
                ]
                last = max(mates, default=-math.inf)
                p1 = max(entry, last + prm.car_length + prm.d0)
                car.gen += 1
                car.stop = car.pend_stop
            car.p = p1
        q = (a_e - self.ego_a) / dt / prm.j_max
        penalty = q * q * (dt / prm.time_limit)
        self.ego_p, self.ego_v, self.ego_a = ep1, ev1, a_e
        self.substep += 1
        if hit:
            return PaperCOutcome.COLLISION, prm.r_collision
        goal = -((W if self.bidir else 0.0) + 0.5 * W + prm.goal_distance)
        if ep1 <= goal:
            return PaperCOutcome.GOAL, prm.r_goal
        return PaperCOutcome.NONE, -penalty

    def slot_cars(self) -> list[int]:
        if self.prm.slot_order == "fixed":
            return list(range(len(self.cars)))
        cars = self.cars
        return sorted(range(len(cars)), key=lambda j: (cars[j].p if cars[j].alive else math.inf, j))

    def step(self, action: int) -> tuple[int, float]:
        prm = self.prm
        target = None
        if 2 <= action < prm.fallback_action:
            car = self.cars[self.slot_cars()[action - 2]]
            target = car if car.alive else None
        out, total = PaperCOutcome.NONE, 0.0
        gens = [c.gen for c in self.cars]
        for _ in range(prm.substep_pattern[self.steps % len(prm.substep_pattern)]):
            out, r = self.physics_step(action, target)
            total += r
            if out != PaperCOutcome.NONE:
                break
        for j, c in enumerate(self.cars):
            if c.gen != gens[j]:
                c.pend_stop = self._pending_stop(j, c)
        if out == PaperCOutcome.NONE and self.substep >= prm.limit_substeps:
            out = PaperCOutcome.TIMEOUT
        self.steps += 1
        self.fallback_steps += action == prm.fallback_action
        self.ret += total
        return int(out), total

    # --- observation ----------------------------------------------------------------------
    def observe(self, mode: str = "observed") -> tuple[list[float], list[bool]]:
        prm, W = self.prm, self.prm.lane_width
        P, V, A = prm.pos_scale, prm.v_scale, prm.a_scale
        norm = mode == "observed"
        f = (lambda x, s: _clip1(x / s)) if norm else (lambda x, s: x)
        goal = -((W if self.bidir else 0.0) + 0.5 * W + prm.goal_distance)
        obs = [f(self.ego_p - goal, P), f(self.ego_v, V), f(self.ego_a, A)]
        mask = []
        for j in self.slot_cars():
            c = self.cars[j]
            mask.append(c.alive)
            if not c.alive:
                obs += [-1.0] * 6
                continue
            pe = self.ego_p + c.lane * W
            obs += [
                f(pe, P),
                f(pe + 0.5 * W, P),
                f(c.p, P),
                f(c.p + 0.5 * W, P),
                f(c.v, V),
                f(c.a, A),
            ]
        return obs, mask


class PaperCReferenceVecEnv(ReferenceLoop):
    """A list of PaperCRefEnv with the episode counter and same-step autoreset of
    PaperCVecEnv (slot i starts episode i; finished slots take the next indices in order).
    info: car_mask; after a step also outcome, episode_index, episode_time, episode_return,
    fallback_steps, final_obs (a list: None where the episode goes on)."""

    env_type = PaperCRefEnv
    outcomes = PaperCOutcome
    observed = (("car_mask", bool),)
    episode_fields = (
        ("episode_return", "ret", np.float64),
        ("fallback_steps", "fallback_steps", np.int64),
    )
