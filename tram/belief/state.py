"""The particle filter's array types, shared by its numpy, numba and reference paths: the
batched belief (`BeliefState`) and one update's random numbers (`StepNoise`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass
class BeliefState:
    """The particle sets of E environments (arrays, leading axis E)."""

    ids: np.ndarray  # (E, N) int64, car_id of the car tracked in the slot, -1 = empty
    age: np.ndarray  # (E, N) int64, decision steps since the car was first observed
    p: np.ndarray  # (E, M, N) float64, m: particle position (distance to the zone)
    v: np.ndarray  # (E, M, N) float64, m/s: particle velocity
    yld: np.ndarray  # (E, M, N) bool, particle intention: True = yield, False = take way
    inv_vdes: np.ndarray  # (E, M, N) float64, s/m: 1 / desired speed assumed by the particle
    k_ab: (
        np.ndarray
    )  # (E, M, N) float64: 1 / (2 sqrt(a_max alpha_b)) of the particle's alpha_b (D.8)
    logw: np.ndarray  # (E, M) float64, normalised log weights of the joint particles
    ess: np.ndarray  # (E,) float64, effective sample size after the last weighting
    resampled: np.ndarray  # (E,) bool, resampled in the last update
    ego_cleared: np.ndarray  # (E,) bool, ego had cleared the conflict zone at the last update

    @classmethod
    def empty(cls, num_envs: int, n_particles: int, n_cars: int) -> BeliefState:
        E, M, N = num_envs, n_particles, n_cars
        return cls(
            ids=np.full((E, N), -1, np.int64),
            age=np.zeros((E, N), np.int64),
            p=np.zeros((E, M, N)),
            v=np.zeros((E, M, N)),
            yld=np.zeros((E, M, N), bool),
            inv_vdes=np.ones((E, M, N)),
            k_ab=np.ones((E, M, N)),
            logw=np.full((E, M), -np.log(M)),
            ess=np.full(E, float(M)),
            resampled=np.zeros(E, bool),
            ego_cleared=np.zeros(E, bool),
        )

    @property
    def present(self) -> np.ndarray:
        """(E, N) bool, slots that track a car."""
        return self.ids >= 0

    def weights(self) -> np.ndarray:
        """(E, M) normalised weights."""
        return np.exp(self.logw)

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def copy(self) -> BeliefState:
        return BeliefState(**{k: a.copy() for k, a in self.as_dict().items()})

    def take(self, idx: np.ndarray) -> BeliefState:
        """The sub-batch of environments `idx` (copies)."""
        return BeliefState(**{k: a[idx] for k, a in self.as_dict().items()})

    def clear(self, mask: np.ndarray) -> None:
        """Forget every car of the environments in `mask` (E,) bool, in place (new episode)."""
        M = self.logw.shape[1]
        self.ids[mask] = -1
        self.age[mask] = 0
        self.p[mask] = 0.0
        self.v[mask] = 0.0
        self.yld[mask] = False
        self.inv_vdes[mask] = 1.0
        self.k_ab[mask] = 1.0
        self.logw[mask] = -np.log(M)
        self.ess[mask] = float(M)
        self.resampled[mask] = False
        self.ego_cleared[mask] = False


@dataclass
class StepNoise:
    """Every random number one update consumes.

    `init` rows belong to the new cars in row-major (env, slot) order of `associate`'s `new`.
    """

    flip_u: np.ndarray  # (E, M, N) uniform [0, 1): intention switch where < xi
    accel: np.ndarray  # (E, M, N) standard normal: acceleration noise / sigma_a
    resample_u: np.ndarray  # (E,) uniform [0, 1): offset of systematic resampling
    init: np.ndarray  # (K, M, 5): z_p, z_v standard normal; u_vdes, u_ab, u_order uniform [0, 1)


def noise_pairs(n_cars: int) -> int:
    """Hash coordinates per particle for the per-car noise: one hash serves cars 2j and 2j + 1."""
    return (n_cars + 1) // 2
