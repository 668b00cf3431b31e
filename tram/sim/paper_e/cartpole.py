"""CartPole (Barto et al. 1983), Paper E §8, with gymnasium's `CartPoleEnv` dynamics.

The classic cart and pole, integrated by explicit Euler with step `tau` exactly as
gymnasium 1.x writes it (`kinematics_integrator = "euler"`); a task of the family is its
physical parameters, named as gymnasium's attributes: `length` (half the pole's length, as
gymnasium's), `masspole`, `masscart`, `gravity`, `force_mag`, `tau`. Action 0 pushes left
(-force_mag), 1 right. Reward 1 for every step, the last one included. The episode ends
"fallen" (terminal) once |x| > x_threshold or |theta| > theta_threshold (gymnasium's 2.4 m and
12 degrees), else "horizon" (a truncation) after `horizon` steps (500, CartPole-v1's limit).
The initial state is U(-0.05, 0.05)^4 from the counter RNG, keyed by (seed, episode).
Observation "state": (x, x_dot, theta, theta_dot) as float32 (gymnasium's); the simulator
keeps float64 (`sim.state.x`, ...).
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

from .params import TaskParams, check_discrete
from .streams import T_E_CARTPOLE_INIT

NAMES = ("x", "x_dot", "theta", "theta_dot")


@dataclass(frozen=True)
class CartPoleParams(TaskParams):
    length: float = 0.5  # half the pole's length (gymnasium's `length`)
    masspole: float = 0.1
    masscart: float = 1.0
    gravity: float = 9.8
    force_mag: float = 10.0
    tau: float = 0.02
    horizon: int = 500
    x_threshold: float = 2.4
    theta_threshold_radians: float = 12 * 2 * math.pi / 360
    init_bound: float = 0.05  # initial state ~ U(-init_bound, init_bound)^4

    def __post_init__(self) -> None:
        self._check_types()
        positive = ("length", "masspole", "masscart", "tau", "x_threshold")
        if any(getattr(self, k) <= 0 for k in positive) or self.horizon < 1:
            raise ValueError(f"{', '.join(positive)} must be positive and horizon >= 1")
        if self.theta_threshold_radians <= 0 or self.init_bound < 0:
            raise ValueError("theta_threshold_radians must be positive, init_bound >= 0")


class CartPoleOutcome(IntEnum):
    NONE = 0
    FALLEN = 1
    HORIZON = 2

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass
class CartPoleState:
    x: np.ndarray
    x_dot: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    steps: np.ndarray
    substep: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray

    def vector(self) -> np.ndarray:
        """(E, 4) float64 (x, x_dot, theta, theta_dot)."""
        return np.stack([self.x, self.x_dot, self.theta, self.theta_dot], axis=1)


def initial_state(params: CartPoleParams, seed: int, episodes: np.ndarray) -> np.ndarray:
    """(n, 4) initial states of `episodes` of `seed`: U(-b, b) per component."""
    keys = rng.episode_key(seed, np.asarray(episodes, np.int64))[:, None]
    u = rng.uniform(keys, T_E_CARTPOLE_INIT, 0, np.arange(4)[None, :])
    b = params.init_bound
    return -b + (2.0 * b) * u


def dynamics(params: CartPoleParams, state: tuple, force: np.ndarray) -> tuple:
    """One Euler step of (x, x_dot, theta, theta_dot) under `force`, as gymnasium's step."""
    p = params
    x, x_dot, theta, theta_dot = state
    total_mass = p.masspole + p.masscart
    polemass_length = p.masspole * p.length
    costheta = np.cos(theta)
    sintheta = np.sin(theta)
    temp = (force + polemass_length * np.square(theta_dot) * sintheta) / total_mass
    thetaacc = (p.gravity * sintheta - costheta * temp) / (
        p.length * (4.0 / 3.0 - p.masspole * np.square(costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    x = x + p.tau * x_dot
    x_dot = x_dot + p.tau * xacc
    theta = theta + p.tau * theta_dot
    theta_dot = theta_dot + p.tau * thetaacc
    return x, x_dot, theta, theta_dot


def linearize(params: CartPoleParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the Euler step linearised at the upright rest state: x' ~ A x + B u, with
    the force u * force_mag (u = -1 for action 0, +1 for action 1). Paper E's linear-Gaussian
    model class for CartPole (docs/assumptions.md); exact for `dynamics` to first order."""
    p = params
    total = p.masspole + p.masscart
    denom = p.length * (4.0 / 3.0 - p.masspole / total)
    dth_dtheta = p.gravity / denom  # d thetaacc / d theta at theta = 0
    dth_dforce = -1.0 / (total * denom)
    k = p.masspole * p.length / total
    dx_dtheta = -k * dth_dtheta  # xacc = F / M - (m l / M) thetaacc at theta = 0
    dx_dforce = 1.0 / total - k * dth_dforce
    t = p.tau
    A = np.array(
        [
            [1.0, t, 0.0, 0.0],
            [0.0, 1.0, t * dx_dtheta, 0.0],
            [0.0, 0.0, 1.0, t],
            [0.0, 0.0, t * dth_dtheta, 1.0],
        ]
    )
    B = np.array([[0.0], [t * dx_dforce], [0.0], [t * dth_dforce]]) * p.force_mag
    return A, B


class CartPoleSim:
    """E cart-poles of one task as float64 arrays."""

    def __init__(self, params: CartPoleParams, num_envs: int, seed: int, observation, backend):
        self.params, self.num_envs, self.seed, self.backend = params, int(num_envs), seed, "numpy"
        self.layout = layout(params)
        E = self.num_envs
        f, z = np.zeros(E), np.zeros(E, np.int64)
        self.state = CartPoleState(
            f.copy(), f.copy(), f.copy(), f.copy(), z.copy(), z.copy(), z.copy(), f.copy()
        )

    def reset_slots(self, env: np.ndarray, episodes: np.ndarray) -> None:
        s = self.state
        x0 = initial_state(self.params, self.seed, episodes)
        s.x[env], s.x_dot[env], s.theta[env], s.theta_dot[env] = x0.T
        s.steps[env], s.substep[env] = 0, 0
        s.ep_index[env], s.ep_return[env] = episodes, 0.0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, s = self.params, self.state
        force = np.where(actions == 1, p.force_mag, -p.force_mag)
        s.x, s.x_dot, s.theta, s.theta_dot = dynamics(
            p, (s.x, s.x_dot, s.theta, s.theta_dot), force
        )
        fallen = (
            (s.x < -p.x_threshold)
            | (s.x > p.x_threshold)
            | (s.theta < -p.theta_threshold_radians)
            | (s.theta > p.theta_threshold_radians)
        )
        reward = np.ones(self.num_envs)
        s.steps += 1
        s.ep_return += reward
        outcome = np.where(
            fallen,
            CartPoleOutcome.FALLEN,
            np.where(s.steps >= p.horizon, CartPoleOutcome.HORIZON, CartPoleOutcome.NONE),
        )
        return outcome.astype(np.int8), reward


def layout(params: CartPoleParams) -> FlatLayout:
    return FlatLayout(4, NAMES)


def observation_space(params: CartPoleParams) -> spaces.Box:
    """gymnasium's: twice the thresholds on x and theta, unbounded speeds."""
    high = np.array(
        [params.x_threshold * 2, np.inf, params.theta_threshold_radians * 2, np.inf], np.float32
    )
    return spaces.Box(-high, high, dtype=np.float32)


class CartPoleVecEnv(BatchVecEnv):
    params_type = CartPoleParams
    sim_type = CartPoleSim
    outcomes = CartPoleOutcome
    truncations = (CartPoleOutcome.HORIZON,)

    def single_spaces(self):
        return observation_space(self.params), spaces.Discrete(2)

    def observe(self, idx=None):
        v = self.sim.state.vector()
        return (v if idx is None else v[idx]).astype(np.float32), {}

    def check_actions(self, actions):
        return check_discrete(actions, self.num_envs, 2)


class CartPoleEnv(BatchOfOneEnv):
    vector_env = CartPoleVecEnv
