"""Reference implementation of the STG simulator: one Python object per environment, loops
over vehicles, scalar arithmetic.

It implements the same step as the vectorised simulator (same parameters, same counter-RNG
draws, same order of floating-point operations) in the most direct way, and serves as (a) the
baseline of bench/bench_env_stg.py and (b) the oracle of the equivalence test. Nothing here is
vectorised, and nothing of tram.control is used: eqs. A.1-A.4 are written out again below.
"""

from __future__ import annotations

import numpy as np

from tram.sim import rng
from tram.sim.reference_idm import zone_interval
from tram.sim.reference_loop import ReferenceLoop, ScalarEnv

from . import streams
from .outcomes import STGOutcome
from .params import STGParams
from .spawn import ABSENT_P, intention_thresholds
from .state import CAUTIOUS, TAKE_WAY

KEEP_SPEED, STOP, FOLLOW_FIRST = 0, 1, 2


class RefCar:
    __slots__ = ("a", "alive", "intention", "lane", "p", "v", "v_set")

    def __init__(self) -> None:
        self.alive, self.lane, self.p, self.v, self.a = False, 0, ABSENT_P, 0.0, 0.0
        self.v_set, self.intention = 0.0, 0


def _clip1(x: float) -> float:
    return min(max(x, -1.0), 1.0)


class STGRefEnv(ScalarEnv):
    """One STG environment, scalar code."""

    car_type = RefCar
    slots = "n_obs_cars"
    prm: STGParams

    def __init__(self, prm: STGParams, seed: int) -> None:
        super().__init__(prm, seed)
        self.thresholds = [float(t) for t in intention_thresholds(prm)]

    # --- reset ----------------------------------------------------------------------------
    def reset(self, episode: int) -> None:
        prm, u = self.prm, self._u
        self.ep, self.key = episode, rng.episode_key_scalar(self.seed, episode)
        C, ld = prm.n_obs_cars, prm.lane_distance
        span_n = prm.n_cars_max - prm.n_cars_min + 1
        n_cars = prm.n_cars_min + min(int(u(streams.T_A_NCARS, 0, 0) * span_n), span_n - 1)
        lanes = [
            int(prm.crossings == 2 and u(streams.T_A_CAR_ROAD, j, 0) < prm.p_second_road)
            for j in range(C)
        ]
        us = [u(streams.T_A_CAR_P, j, 0) for j in range(C)]
        rows = []
        for j in range(n_cars):
            mates = [k for k in range(n_cars) if lanes[k] == lanes[j]]
            rank = sum(1 for k in mates if us[k] < us[j] or (us[k] == us[j] and k < j))
            span = (prm.car_p_max - prm.car_p_min) - (len(mates) - 1) * ld
            p0 = prm.car_p_min + us[j] * span + rank * ld
            dv = prm.car_v_max - prm.car_v_min
            v0 = prm.car_v_min + dv * u(streams.T_A_CAR_V, j, 0)
            ui = u(streams.T_A_INTENTION, j, 0)
            intention = sum(1 for t in self.thresholds if ui >= t)
            rows.append((p0, j, lanes[j], v0, intention))
        rows.sort(key=lambda r: (r[0], r[1]))
        for j, car in enumerate(self.cars):
            car.__init__()
            if j < n_cars:
                car.p, _, car.lane, car.v, car.intention = rows[j]
                car.alive, car.v_set = True, car.v
        dp, dv = prm.ego_p_max - prm.ego_p_min, prm.ego_v_max - prm.ego_v_min
        self.ego_p = prm.ego_p_min + dp * u(streams.T_A_EGO_P, 0, 0)
        self.ego_v = prm.ego_v_min + dv * u(streams.T_A_EGO_V, 0, 0)
        if prm.ego_room_to_stop:
            self.ego_p += self.ego_v * self.ego_v / (2.0 * prm.a_max)
        self.ego_a = 0.0
        self.substep = self.steps = self.invalid_actions = 0
        self.ret = 0.0

    # --- the controller, eqs. A.1-A.4 -----------------------------------------------------
    def _a_p(self, v: float, v_set: float) -> float:
        return self.prm.K * (v_set - v)  # A.1

    def _a_sm(self, x1: float, x2: float) -> float:
        prm = self.prm
        sigma = prm.c1 * x1 + prm.c2 * x2  # A.3
        if prm.phi == 0.0:
            sw = float((sigma > 0.0) - (sigma < 0.0))
        else:
            sw = min(max(sigma * (1.0 / prm.phi), -1.0), 1.0)
        return (prm.mu * sw - prm.c1 * x2) * (1.0 / prm.c2)  # A.2

    def _limit(self, a: float) -> float:
        return min(max(a, -self.prm.a_max), self.prm.a_max)

    # --- dynamics -------------------------------------------------------------------------
    def _visible(self, car: RefCar) -> bool:
        return car.alive and abs(car.p) <= self.prm.sight_range

    def _leader(self, i: int) -> RefCar | None:
        """The nearest alive car ahead of car i on its road (equal distances: lower slot)."""
        car, lead = self.cars[i], None
        for k, o in enumerate(self.cars):
            if k == i or not o.alive or o.lane != car.lane:
                continue
            ahead = o.p < car.p or (o.p == car.p and k < i)
            if ahead and (lead is None or o.p > lead.p):
                lead = o
        return lead

    def _car_acc(self, i: int, lead: RefCar | None) -> float:
        prm, car = self.prm, self.cars[i]
        if not car.alive:
            return 0.0
        delta = prm.start_distance
        a = self._a_p(car.v, car.v_set)
        if lead is not None:
            a = min(a, self._a_sm(lead.p + prm.lane_distance - car.p, lead.v - car.v))
        ego_before = self.ego_p + car.lane * prm.d_cross > -prm.collision_half
        if car.intention != TAKE_WAY and car.p > delta and ego_before:
            a_y = self._a_sm(delta - car.p, -car.v)
            if car.intention == CAUTIOUS:
                a_y = max(a_y, self._a_p(car.v, prm.cautious_ratio * car.v_set))
            a = min(a, a_y)
        return self._limit(a)

    def _stop_line(self) -> tuple[float, bool]:
        prm, pe = self.prm, self.ego_p
        if prm.crossings == 2 and not pe > prm.start_distance:
            pe = pe + prm.d_cross
        return pe, pe > prm.start_distance

    def _ego_acc(self, action: int, target: RefCar | None) -> float:
        prm = self.prm
        a = self._a_p(self.ego_v, prm.v_max)
        if target is not None:
            pe = self.ego_p + target.lane * prm.d_cross
            a = min(self._a_sm(target.p + prm.follow_distance - pe, target.v - self.ego_v), a)
        elif action == STOP:
            pe, ahead = self._stop_line()
            if ahead:
                a = min(self._a_sm(prm.start_distance - pe, 0.0 - self.ego_v), a)
        return self._limit(a)

    def physics_step(self, action: int, target: RefCar | None, leads: list) -> int:
        prm, dt, h = self.prm, self.prm.dt_physics, self.prm.collision_half
        accs = [self._car_acc(i, lead) for i, lead in enumerate(leads)]
        a_e = self._ego_acc(action, target)
        ev1 = max(self.ego_v + a_e * dt, 0.0)
        ep1 = self.ego_p - 0.5 * (self.ego_v + ev1) * dt
        hit = False
        for car, a in zip(self.cars, accs):
            v1 = max(car.v + a * dt, 0.0)
            p1 = car.p - 0.5 * (car.v + v1) * dt
            if car.alive:
                off = car.lane * prm.d_cross
                pe0, pe1 = self.ego_p + off, ep1 + off
                elo, ehi = zone_interval(pe0 - h, pe1 - h, -2.0 * h)
                clo, chi = zone_interval(car.p - h, p1 - h, -2.0 * h)
                hit = hit or max(clo, elo) < min(chi, ehi)
            car.p, car.v, car.a = p1, v1, a
        self.ego_p, self.ego_v, self.ego_a = ep1, ev1, a_e
        self.substep += 1
        if hit:
            return STGOutcome.COLLISION
        if ep1 <= prm.goal_position:
            return STGOutcome.SUCCESS
        return STGOutcome.NONE

    def step(self, action: int) -> tuple[int, float]:
        prm = self.prm
        target = None
        invalid = False
        if action >= FOLLOW_FIRST:
            car = self.cars[action - FOLLOW_FIRST]
            if self._visible(car):
                target = car
            else:
                invalid, action = True, KEEP_SPEED
        a_start = self.ego_a
        leads = [self._leader(i) for i in range(len(self.cars))]  # once per decision
        out = STGOutcome.NONE
        for _ in range(prm.substeps):
            out = self.physics_step(action, target, leads)
            if out != STGOutcome.NONE:
                break
        if out == STGOutcome.NONE and self.substep >= prm.limit_substeps:
            out = STGOutcome.TIMEOUT
        dtau = prm.decision_period
        if out == STGOutcome.SUCCESS:
            r = 1.0 - self.substep * prm.dt_physics * (1.0 / prm.time_limit)
        elif out == STGOutcome.COLLISION:
            r = prm.r_collision
        elif out == STGOutcome.TIMEOUT:
            r = prm.r_timeout
        else:
            q = (self.ego_a - a_start) * (1.0 / (dtau * prm.j_max))
            r = -(q * q) * (dtau / prm.time_limit)
        if prm.invalid_action == "penalty":
            r = r + (prm.r_invalid if invalid else 0.0)
        self.steps += 1
        self.invalid_actions += invalid
        self.ret += r
        return int(out), r

    # --- observation ----------------------------------------------------------------------
    def predicted(self) -> list[float]:
        """a_{t+1}^{e,A} for each action, as the vectorised predicted_accelerations."""
        prm = self.prm
        keep = self._ego_acc(KEEP_SPEED, None)
        out = [keep, self._ego_acc(STOP, None)]
        for car in self.cars:
            out.append(self._ego_acc(FOLLOW_FIRST, car) if self._visible(car) else keep)
        return out[: prm.n_actions]

    def observe(self, mode: str = "observed") -> tuple[list[float], list[bool]]:
        prm = self.prm
        P, V, A = prm.sight_range, prm.v_max, prm.a_max
        f = (lambda x, s: _clip1(x / s)) if mode == "observed" else (lambda x, s: x)
        pe = self.ego_p
        if prm.crossings == 2 and not pe > -prm.collision_half:
            pe = pe + prm.d_cross
        delta = prm.start_distance
        obs = [f(pe, P), f(self.ego_v, V), f(self.ego_a, A), f(delta, P)]
        obs += [f(a, A) for a in self.predicted()]
        mask = []
        for c in self.cars:
            seen = self._visible(c)
            mask.append(seen)
            if not seen:
                obs += [-1.0] * 5
                continue
            pc = self.ego_p + c.lane * prm.d_cross
            obs += [f(pc, P), f(c.p, P), f(c.v, V), f(c.a, A), f(delta, P)]
        return obs, mask


class STGReferenceVecEnv(ReferenceLoop):
    """A list of STGRefEnv with the episode counter and same-step autoreset of STGVecEnv
    (slot i starts episode i; finished slots take the next indices in order). info: car_mask;
    after a step also outcome, episode_index, episode_time, episode_return, invalid_actions,
    final_obs (a list: None where the episode goes on)."""

    env_type = STGRefEnv
    outcomes = STGOutcome
    observed = (("car_mask", bool),)
    episode_fields = (
        ("episode_return", "ret", np.float64),
        ("invalid_actions", "invalid_actions", np.int64),
    )
