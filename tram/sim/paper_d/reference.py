"""Reference implementation: one Python object per environment, loops over vehicles.

It implements the same step as the vectorised simulator (same parameters, same counter-RNG
draws, called with scalars) in the most direct way, and serves as (a) the baseline of
bench/bench_env.py and (b) the oracle of the equivalence test. Nothing here is vectorised.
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
from .observation import layout_for_mode
from .outcomes import Outcome
from .params import IntersectionParams

_SPAWN_EPS = 1e-9


class Car:
    __slots__ = (
        "ab",
        "alive",
        "gen",
        "overtaker",
        "p",
        "released",
        "stand",
        "timer",
        "v",
        "vdes",
        "yld",
    )

    def __init__(self) -> None:
        self.alive, self.p, self.v, self.vdes, self.ab = False, 0.0, 0.0, 0.0, 0.0
        self.yld, self.overtaker, self.gen, self.timer = False, False, 0, 0.0
        self.stand, self.released = 0, False


class RefEnv(ScalarEnv):
    """One environment of the intersection, scalar code."""

    car_type = Car
    slots = "n_cars"
    prm: IntersectionParams

    # --- draws ----------------------------------------------------------------------------
    def _car_values(self, j: int, g: int):
        prm, u = self.prm, self._u
        v0 = prm.v0_min + (prm.v0_max - prm.v0_min) * u(streams.T_V0, j, g)
        vdes = prm.v_desired_min + (prm.v_desired_max - prm.v_desired_min) * u(streams.T_VDES, j, g)
        ab = prm.alpha_b_min + (prm.alpha_b_max - prm.alpha_b_min) * u(streams.T_ALPHA_B, j, g)
        return v0, vdes, ab, u(streams.T_YIELD, j, g) < prm.p_yield

    def _delay(self, j: int, g: int) -> float:
        prm = self.prm
        return prm.respawn_delay_min + (prm.respawn_delay_max - prm.respawn_delay_min) * self._u(
            streams.T_DELAY, j, g
        )

    # --- reset ----------------------------------------------------------------------------
    def reset(self, episode: int) -> None:
        prm = self.prm
        self.ep, self.key = episode, rng.episode_key_scalar(self.seed, episode)
        C = prm.n_cars
        spacing = prm.car_length + prm.d0
        span = prm.p_lim - prm.p_spawn_min - (C - 1) * spacing
        xs = sorted(self._u(streams.T_INIT_P, j, 0) * span for j in range(C))
        c = min(int(self._u(streams.T_CONFLICT, 0, 0) * C), C - 1)
        for j, car in enumerate(self.cars):
            car.alive, car.p, car.gen, car.timer, car.overtaker = (
                True,
                prm.p_spawn_min + xs[j] + j * spacing,
                0,
                0.0,
                False,
            )
            car.stand, car.released = 0, False
            car.v, car.vdes, car.ab, car.yld = self._car_values(j, 0)
            if prm.overtake and j == c:
                car.overtaker, car.yld = True, False
        tti = self.cars[c].p / self.cars[c].v
        self.ego_p = min(max(prm.ego_v0 * tti, prm.ego_start_min), prm.ego_start_max)
        self.ego_v = prm.ego_v0
        self.stop_count = self.substep = self.steps = 0
        self.ret = 0.0
        self.noise = [0.0] * C

    # --- dynamics -------------------------------------------------------------------------
    def _yielding(self, car: Car, ego_cleared: bool) -> bool:
        rule = self.prm.yield_release
        return car.alive and car.yld and not car.released and not (rule != "never" and ego_cleared)

    def _release(self) -> None:
        prm = self.prm
        ego_ok = self.ego_v <= prm.v_stop or self.ego_p > prm.yield_release_distance
        for car in self.cars:
            if not (car.alive and car.yld):
                continue
            if prm.yield_release == "stand_time" and car.stand >= prm.release_substeps:
                car.released = True
            if prm.yield_release == "ego_stopped_or_far" and car.v <= prm.v_stop and ego_ok:
                car.released = True

    def _room(self, j: int, x: float, v0: float) -> bool:
        prm = self.prm
        c, t = prm.respawn_gap_terms
        alive = [car for car in self.cars if car.alive]
        ahead = [car.p for car in alive if prm.respawn_position == "p_lim" or car.p <= x]
        behind = [car for car in alive if prm.respawn_position == "uniform" and car.p > x]
        if x - (max(ahead, default=-math.inf) + prm.car_length) < c + v0 * t:
            return False
        if behind:
            b = min(behind, key=lambda car: car.p)
            return b.p - (x + prm.car_length) >= c + b.v * t
        return True

    def _car_acc(self, i: int, ego_cleared: bool) -> float:
        prm, car = self.prm, self.cars[i]
        lead = lead_car(self.cars, i, lambda other: not (prm.overtake and other.overtaker))
        a_free = idm_free(car.v, car.vdes, prm.a_max, prm.delta)
        a_lead = lead_interaction(car, lead, prm.a_max, car.ab, prm)
        if prm.overtake and car.overtaker:
            a = a_free
        elif self._yielding(car, ego_cleared):
            a = idm_interaction(
                car.v, car.v, max(car.p, prm.gap_eps), prm.a_max, car.ab, prm.d0, prm.T_gap
            )
            if lead is not None:
                a = min(a, a_lead)
        else:
            a = a_free + a_lead
        a = max(a, -prm.b_max)
        return a + self.noise[i] if prm.accel_noise > 0.0 else a

    def _ego_acc(self, action: int) -> float:
        prm = self.prm
        if action == 1:
            a = idm_interaction(
                self.ego_v,
                self.ego_v,
                max(self.ego_p, prm.gap_eps),
                prm.a_max,
                prm.ego_alpha_b,
                prm.d0,
                prm.T_gap,
            )
        else:
            a = idm_free(self.ego_v, prm.ego_v_desired, prm.a_max, prm.delta)
        return max(a, -prm.b_max)

    def substep_once(self, action: int) -> int:
        prm, dt, ex = self.prm, self.prm.dt_physics, self.prm.zone_exit
        ego_cleared0 = self.ego_p <= ex
        self._release()
        accs = [self._car_acc(i, ego_cleared0) if c.alive else 0.0 for i, c in enumerate(self.cars)]
        a_e = self._ego_acc(action)
        ev1 = max(self.ego_v + a_e * dt, 0.0)
        ep1 = self.ego_p - 0.5 * (self.ego_v + ev1) * dt
        elo, ehi = zone_interval(self.ego_p, ep1, ex)
        hit = False
        new = []
        for car, a in zip(self.cars, accs):
            if car.alive:
                v1 = max(car.v + a * dt, 0.0)
                p1 = car.p - 0.5 * (car.v + v1) * dt
                clo, chi = zone_interval(car.p, p1, ex)
                if max(clo, elo) < min(chi, ehi):
                    hit = True
                new.append((p1, v1))
            else:
                new.append((car.p, car.v))
        # traffic: removal and respawn
        dead0 = [not c.alive for c in self.cars]
        for j, car in enumerate(self.cars):
            car.p, car.v = new[j]
            if dead0[j]:
                car.timer -= dt
            else:
                car.stand = car.stand + 1 if car.v <= prm.v_stop else 0
                if car.p <= ex:
                    car.alive, car.overtaker, car.released, car.stand = False, False, False, 0
                    car.timer = self._delay(j, car.gen + 1)
        for j, car in enumerate(self.cars):
            if dead0[j] and car.timer <= _SPAWN_EPS:
                g = car.gen + 1
                v0, vdes, ab, yld = self._car_values(j, g)
                x = prm.p_lim
                if prm.respawn_position == "uniform":
                    x = prm.p_spawn_min + (prm.p_lim - prm.p_spawn_min) * self._u(
                        streams.T_INIT_P, j, g
                    )
                if self._room(j, x, v0):
                    car.alive, car.p, car.v, car.vdes, car.ab, car.yld = True, x, v0, vdes, ab, yld
                    car.gen, car.stand, car.released = g, 0, False
                    break  # at most one car per substep
                if prm.respawn_queue == "first":
                    break  # only the first ready slot is a candidate
        self.ego_p, self.ego_v = ep1, ev1
        self.stop_count = self.stop_count + 1 if ev1 <= prm.v_stop else 0
        self.substep += 1
        if hit:
            return Outcome.COLLISION
        if ep1 <= -(prm.lane_width + prm.goal_distance):
            return Outcome.GOAL
        if self.stop_count >= prm.stop_substeps:
            ego_cleared = ep1 <= ex
            waiting = [c for c in self.cars if self._yielding(c, ego_cleared) and c.v <= prm.v_stop]
            if prm.deadlock_rule == "near_yielder":
                waiting = [c for c in waiting if c.p <= prm.deadlock_distance]
            if prm.deadlock_rule == "all_standing" and any(
                c.v > prm.v_stop for c in self.cars if c.alive
            ):
                waiting = []
            return Outcome.DEADLOCK if waiting else Outcome.SAFE_STOP
        return Outcome.NONE

    def _switch_and_noise(self) -> None:
        """Start of a decision step: intention switches and acceleration noise (dynamics.
        switch_intentions, dynamics.accel_noise), one car at a time."""
        prm = self.prm
        self.noise = [0.0] * len(self.cars)
        for j, car in enumerate(self.cars):
            if prm.intention_switch > 0.0:
                can_stop = car.p - car.v * car.v / (2.0 * prm.b_max) > prm.d0
                ok = car.alive and not car.released and not car.overtaker and car.p > 0.0
                if ok and (car.yld or can_stop):
                    if self._u(streams.T_SWITCH, self.steps, j) < prm.intention_switch:
                        car.yld = not car.yld
            if prm.accel_noise > 0.0:
                z = rng.normal_pair_icdf_scalar(self.key, streams.T_ACCEL, self.steps, j)[0]
                self.noise[j] = prm.accel_noise * z

    def step(self, action: int) -> tuple[int, float]:
        prm = self.prm
        out = Outcome.NONE
        self._switch_and_noise()
        for _ in range(prm.n_substeps):
            out = self.substep_once(action)
            if out != Outcome.NONE:
                break
        if out == Outcome.NONE and self.substep >= prm.limit_substeps:
            out = Outcome.TIMEOUT
        r = {
            Outcome.GOAL: prm.r_goal,
            Outcome.COLLISION: prm.r_collision,
            Outcome.SAFE_STOP: prm.r_safe_stop,
            Outcome.DEADLOCK: prm.r_deadlock,
        }.get(out, prm.r_step)
        self.steps += 1
        self.ret += r
        return int(out), r

    # --- observation ----------------------------------------------------------------------
    def observe(self, mode: str) -> tuple[list[float], list[float], list[int]]:
        prm = self.prm
        ego = [
            self.ego_p + (prm.lane_width + prm.goal_distance),
            self.ego_p,
            self.ego_v,
            self.stop_count * prm.dt_physics,
        ]
        rows = []
        for j, c in enumerate(self.cars):
            if not c.alive:
                continue
            zp, zv = rng.normal_pair_scalar(self.key, streams.T_NOISE, self.steps, j)
            ph, vh = c.p + prm.sigma_p * zp, c.v + prm.sigma_v * zv
            k = ph if mode == "observed" else c.p
            rows.append((k, j, ph, vh, c))
        rows.sort(key=lambda r: (r[0], r[1]))
        obs, orc, ids = list(ego), list(ego), []
        for _, j, ph, vh, c in rows:
            y = c.yld and not c.released  # the intention that drives the car now
            true = [c.p, c.v, float(not y), float(y)]
            obs += {"observed": [ph, vh], "true": true[:2]}.get(mode, true)
            orc += true
            ids.append((self.ep << 20) | (j << 16) | c.gen)
        F = 4 if mode == "oracle" else 2
        obs += [-1.0] * (F * (prm.n_obs_cars - len(rows)))
        orc += [-1.0] * (4 * (prm.n_obs_cars - len(rows)))
        ids += [-1] * (prm.n_obs_cars - len(rows))
        return obs, orc, ids


class ReferenceVecEnv(ReferenceLoop):
    """A list of RefEnv with the same episode counter and same-step autoreset as the
    vectorised IntersectionVecEnv (slot i starts episode i; finished slots take the next
    indices in slot order). info: oracle_obs, car_id; after a step also outcome,
    episode_index, episode_time, final_obs (a list: None where the episode goes on)."""

    env_type = RefEnv
    outcomes = Outcome
    observed = (("oracle_obs", np.float32), ("car_id", np.int64))

    def __init__(
        self, params: IntersectionParams, num_envs: int, seed: int, observation: str = "observed"
    ) -> None:
        super().__init__(params, num_envs, seed, observation)
        self.layout = layout_for_mode(observation, params.n_obs_cars)
