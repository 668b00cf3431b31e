"""LQR after the DeepMind Control Suite's `lqr` domain (Paper E §8: dm_LQR_2_1, dm_LQR_6_2).

dm_control's model (suite/lqr.py, lqr.xml): `n_bodies` spheres of radius 0.1 and density 1000
(mass 4/3 pi 0.1^3 1000 = 4.18879 each), each on a slide joint nested in the previous body's
frame, so the joint positions q_i are displacements relative to the parent and the mass matrix
is M_ij = m (n - max(i, j)) (0-based); each joint has a spring of stiffness k_i ~ U(15, 25)
(no damping, no gravity along the slide axis, no contacts); motors act on the first
`n_actuators` joints (gear 1, no control range). MuJoCo's Euler step (dt = 0.03) is
semi-implicit: v' = v + dt M^-1 (-K q + B0 u), then q' = q + dt v'. So the task is linear,
x' = A x + B u with x = (q, v) (`linear_model`).

Reward (dm_control's LQRLevel.get_reward, after the step): 1 - 0.5 |q'|^2 - 0.1 * 0.5 |u|^2,
q' the joint positions after the step and u the applied control (the thesis' quadratic cost
s^T Q s + a^T R a with Q = 0.5 on positions, 0 on velocities, R = 0.05: `cost_matrices`).
Outcomes: "converged" (terminal: |x| < 1e-6, dm_control's termination) and "horizon" (a
truncation after `horizon` steps; dm_control's own limit is infinite).
Initial state (dm_control's initialize_episode): q = sqrt(2) z / |z|, z ~ N(0, I), v = 0, from
the counter RNG keyed by (seed, episode).

A task is its params: the stiffness vector `stiffness` (explicit), or `task_seed`, from which
`resolve` draws it (and then writes it out, so the resolved params name the task either way).
Observation "state": (q, v), float64; actions: (E, n_actuators) float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from gymnasium import spaces

from tram.contract.envs import FlatLayout
from tram.sim import rng
from tram.sim.batch_env import BatchOfOneEnv, BatchVecEnv

from .params import TaskParams, check_box
from .streams import T_E_LQR_INIT, T_E_LQR_STIFFNESS

#: a sphere of radius 0.1 and MuJoCo's default density 1000 (dm_control's lqr.xml)
SPHERE_MASS = 4.0 / 3.0 * math.pi * 0.1**3 * 1000.0
PRESETS = {"lqr_2_1": (2, 1), "lqr_6_2": (6, 2)}  # dm_control task: (n_bodies, n_actuators)
CONTROL_COST_COEF = 0.1  # dm_control's _CONTROL_COST_COEF
TERMINAL_TOL = 1e-6  # dm_control's LQRLevel._TERMINAL_TOL on |state|


def draw_stiffness(n_bodies: int, task_seed: int, lo: float = 15.0, hi: float = 25.0):
    """A task's stiffness vector k ~ U(lo, hi)^n from its task seed (counter RNG)."""
    key = rng.episode_key(int(task_seed), np.zeros(1, np.int64))
    u = rng.uniform(key, T_E_LQR_STIFFNESS, 0, np.arange(n_bodies))
    return tuple(float(k) for k in lo + (hi - lo) * u)


@dataclass(frozen=True)
class LqrParams(TaskParams):
    n_bodies: int = 2
    n_actuators: int = 1
    stiffness: tuple[float, ...] = ()  # one per joint; empty: drawn from task_seed
    task_seed: int | None = None  # where stiffness is drawn from (None with stiffness: unused)
    stiffness_range: tuple[float, ...] = (15.0, 25.0)
    mass: float = SPHERE_MASS
    dt: float = 0.03
    control_cost: float = CONTROL_COST_COEF
    horizon: int = 1000

    def __post_init__(self) -> None:
        self._check_types()
        if not 1 <= self.n_actuators <= self.n_bodies:
            raise ValueError("need 1 <= n_actuators <= n_bodies")
        if self.mass <= 0 or self.dt <= 0 or self.horizon < 1 or self.control_cost < 0:
            raise ValueError("mass and dt must be positive, control_cost >= 0, horizon >= 1")
        if (
            len(self.stiffness_range) != 2
            or not 0 < self.stiffness_range[0] <= self.stiffness_range[1]
        ):
            raise ValueError("stiffness_range must be [lo, hi] with 0 < lo <= hi")
        lo, hi = (float(v) for v in self.stiffness_range)
        object.__setattr__(self, "stiffness_range", (lo, hi))
        if self.task_seed is not None:
            object.__setattr__(self, "task_seed", int(self.task_seed))
        given = tuple(float(k) for k in self.stiffness)
        if not given:
            seed = 0 if self.task_seed is None else int(self.task_seed)
            object.__setattr__(self, "task_seed", seed)
            given = draw_stiffness(self.n_bodies, seed, lo, hi)
        elif self.task_seed is not None and given != draw_stiffness(
            self.n_bodies, int(self.task_seed), lo, hi
        ):
            raise ValueError(
                "stiffness and task_seed name different tasks: give one of them "
                "(stiffness with task_seed must be the vector that seed draws)"
            )
        if len(given) != self.n_bodies or min(given) <= 0:
            raise ValueError(f"stiffness needs {self.n_bodies} positive values, got {list(given)}")
        object.__setattr__(self, "stiffness", given)

    @classmethod
    def preset(cls, name: str, **overrides) -> LqrParams:
        """dm_control's lqr_2_1 or lqr_6_2 (its body and actuator counts) with `overrides`."""
        n, m = PRESETS[name]
        return cls.from_dict({"n_bodies": n, "n_actuators": m, **overrides})

    @property
    def state_dim(self) -> int:
        return 2 * self.n_bodies


def mass_matrix(params: LqrParams) -> np.ndarray:
    """M_ij = m (n - max(i, j)): nested slide joints along one axis (relative coordinates)."""
    n = params.n_bodies
    i = np.arange(n)
    return params.mass * (n - np.maximum(i[:, None], i[None, :])).astype(np.float64)


def actuation(params: LqrParams) -> np.ndarray:
    """(n_bodies, n_actuators): motor j drives joint j."""
    return np.eye(params.n_bodies, params.n_actuators)


def continuous_model(params: LqrParams) -> tuple[np.ndarray, np.ndarray]:
    """(M^-1 K, M^-1 B0): q'' = -M^-1 K q + M^-1 B0 u."""
    Minv = np.linalg.inv(mass_matrix(params))
    return Minv @ np.diag(params.stiffness), Minv @ actuation(params)


def linear_model(params: LqrParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the discrete-time system x' = A x + B u, x = (q, v), the simulator's step."""
    n, dt = params.n_bodies, params.dt
    MK, MB = continuous_model(params)
    eye = np.eye(n)
    A = np.block([[eye - dt * dt * MK, dt * eye], [-dt * MK, eye]])
    B = np.vstack([dt * dt * MB, dt * MB])
    return A, B


def cost_matrices(params: LqrParams) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R): reward = 1 - x'^T Q x' - u^T R u, x' the state after the step."""
    n = params.n_bodies
    Q = np.zeros((2 * n, 2 * n))
    Q[:n, :n] = 0.5 * np.eye(n)
    return Q, 0.5 * params.control_cost * np.eye(params.n_actuators)


def reward(params: LqrParams, q_next: np.ndarray, u: np.ndarray) -> np.ndarray:
    """dm_control's: 1 - (0.5 |q'|^2 + control_cost * 0.5 |u|^2), per row."""
    state_cost = 0.5 * np.sum(q_next * q_next, axis=-1)
    control_cost = 0.5 * np.sum(u * u, axis=-1)
    return 1.0 - (state_cost + control_cost * params.control_cost)


class LqrOutcome(IntEnum):
    NONE = 0
    CONVERGED = 1
    HORIZON = 2

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass
class LqrState:
    q: np.ndarray  # (E, n) joint positions
    v: np.ndarray  # (E, n) joint velocities
    steps: np.ndarray
    substep: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray

    def vector(self) -> np.ndarray:
        """(E, 2n) float64 (q, v)."""
        return np.concatenate([self.q, self.v], axis=1)


def initial_positions(params: LqrParams, seed: int, episodes: np.ndarray) -> np.ndarray:
    """(e, n): sqrt(2) z / |z|, z ~ N(0, I) (AS241 inversion of the counter RNG)."""
    n = params.n_bodies
    keys = rng.episode_key(seed, np.asarray(episodes, np.int64))[:, None]
    z1, z2 = rng.normal_pair_icdf(keys, T_E_LQR_INIT, 0, np.arange((n + 1) // 2)[None, :])
    z = np.stack([z1, z2], axis=2).reshape(len(keys), -1)[:, :n]
    return math.sqrt(2.0) * z / np.linalg.norm(z, axis=1, keepdims=True)


def _matvec(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x @ M.T, row by row in a fixed order: a row's bits do not depend on the batch size (a
    BLAS product's may), so an episode is a function of (seed, episode) alone."""
    out = np.zeros((x.shape[0], M.shape[0]))
    for j in range(M.shape[1]):
        out += x[:, j : j + 1] * M[:, j]
    return out


class LqrSim:
    """E copies of one LQR task as float64 arrays."""

    def __init__(self, params: LqrParams, num_envs: int, seed: int, observation, backend):
        self.params, self.num_envs, self.seed, self.backend = params, int(num_envs), seed, "numpy"
        self.layout = layout(params)
        E, n = self.num_envs, params.n_bodies
        self._MK, self._MB = continuous_model(params)
        z = np.zeros(E, np.int64)
        self.state = LqrState(
            np.zeros((E, n)), np.zeros((E, n)), z.copy(), z.copy(), z.copy(), np.zeros(E)
        )

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        s = self.state
        s.q[env] = initial_positions(self.params, self.seed, episodes)
        s.v[env] = 0.0
        s.steps[env], s.substep[env] = 0, 0
        s.ep_index[env], s.ep_return[env] = episodes, 0.0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, s = self.params, self.state
        acc = _matvec(-self._MK, s.q) + _matvec(self._MB, actions)
        s.v = s.v + p.dt * acc  # semi-implicit Euler: the velocity first,
        s.q = s.q + p.dt * s.v  # then the position with the new velocity
        r = reward(p, s.q, actions)
        s.steps += 1
        s.ep_return += r
        converged = np.linalg.norm(s.vector(), axis=1) < TERMINAL_TOL
        outcome = np.where(
            converged,
            LqrOutcome.CONVERGED,
            np.where(s.steps >= p.horizon, LqrOutcome.HORIZON, LqrOutcome.NONE),
        )
        return outcome.astype(np.int8), r


def layout(params: LqrParams) -> FlatLayout:
    n = params.n_bodies
    names = tuple(f"q_{i}" for i in range(n)) + tuple(f"v_{i}" for i in range(n))
    return FlatLayout(2 * n, names)


class LqrVecEnv(BatchVecEnv):
    params_type = LqrParams
    sim_type = LqrSim
    outcomes = LqrOutcome
    truncations = (LqrOutcome.HORIZON,)

    def single_spaces(self):
        n, m = self.params.n_bodies, self.params.n_actuators
        obs = spaces.Box(-np.inf, np.inf, (2 * n,), np.float64)
        return obs, spaces.Box(-np.inf, np.inf, (m,), np.float64)

    def observe(self, idx=None):
        v = self.sim.state.vector()
        return (v if idx is None else v[idx]), {}

    def check_actions(self, actions):
        return check_box(actions, self.num_envs, self.params.n_actuators)


class LqrEnv(BatchOfOneEnv):
    vector_env = LqrVecEnv
