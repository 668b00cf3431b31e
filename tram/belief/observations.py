"""Network inputs built from a belief (Paper D section 3.3, Table 1, Figs. 3-4).

    QID      [s_ego, {p_hat, v_hat, zeta_tw^ID, zeta_yd^ID}_n]     intention marginal (D.19)
    QMDP-IE  [s_ego, {p_hat, v_hat, one-hot(zeta^IE)}_n]           thresholded marginal (D.21)
    QMDP     one oracle state (D.11) per particle, [s_ego, {p, v, zeta}_n[m]]   (D.20)
    QPF      [s_ego, particles (M x N x 4), weights (M)]           whole particle set (Fig. 3)

QID and QMDP-IE share the oracle's layout (car features p, v, zeta_tw, zeta_yd), so QMDP-IE
runs the Oracle DQN's network unchanged. Absent car slots are -1 in every feature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tram.sim.layout import ObservationLayout
from tram.sim.paper_d.observation import EGO_FEATURES

from .particle_filter import ABSENT, BeliefState, particle_states

QID_CAR_FEATURES = ("p_hat", "v_hat", "zeta_tw", "zeta_yd")
PARTICLE_CAR_FEATURES = ("p", "v", "zeta_tw", "zeta_yd")


def qid_layout(n_cars: int) -> ObservationLayout:
    """Layout of the QID / QMDP-IE input: observed state plus the intention estimate."""
    return ObservationLayout(len(EGO_FEATURES), n_cars, 4, EGO_FEATURES, QID_CAR_FEATURES)


@dataclass(frozen=True)
class ParticleLayout:
    """Flat QPF input: ego features, then M particle blocks of N cars x F features, then the
    M particle weights. `dim` is the replay width; `particle_layout` the per-particle layout."""

    ego_dim: int
    n_cars: int
    car_features: int
    n_particles: int
    ego_names: tuple[str, ...] = EGO_FEATURES
    car_names: tuple[str, ...] = PARTICLE_CAR_FEATURES

    @property
    def dim(self) -> int:
        return self.ego_dim + self.n_particles * (self.n_cars * self.car_features + 1)

    @property
    def particle_layout(self) -> ObservationLayout:
        return ObservationLayout(
            self.ego_dim, self.n_cars, self.car_features, self.ego_names, self.car_names
        )


def intention_features(p_yield: np.ndarray, threshold: float | None = None) -> np.ndarray:
    """(E, N, 2) [zeta_tw, zeta_yd]: the marginal of D.19 (threshold None) or the one-hot
    estimate of D.21 (yield iff P(yield) > threshold). Absent cars (NaN) give -1."""
    p = np.asarray(p_yield, np.float64)
    absent = ~np.isfinite(p)
    yd = (p > threshold).astype(np.float64) if threshold is not None else p
    z = np.stack([1.0 - yd, yd], axis=-1)
    return np.where(absent[..., None], ABSENT, z)


def estimate_observation(
    ego: np.ndarray, cars: np.ndarray, p_yield: np.ndarray, threshold: float | None = None
) -> np.ndarray:
    """QID (threshold None) or QMDP-IE input (E, 4 + 4N) float32 from the ego features (E, 4),
    the observed cars (E, N, 2) = [p_hat, v_hat] and P(yield) (E, N) of the same slots."""
    E, N = p_yield.shape
    z = intention_features(p_yield, threshold)
    absent = ~np.isfinite(np.asarray(p_yield, np.float64))
    c = np.where(absent[..., None], ABSENT, np.asarray(cars, np.float64)[..., :2])
    block = np.concatenate([c, z], axis=-1).reshape(E, N * 4)
    return np.concatenate([np.asarray(ego, np.float64), block], axis=1).astype(np.float32)


def particle_observations(ego: np.ndarray, s: BeliefState) -> np.ndarray:
    """QMDP input: one oracle-style observation per particle, (E, M, 4 + 4N) float32, car
    slots sorted nearest first by the particle's own positions (as the oracle sorts)."""
    x = particle_states(s, sort=True)
    E, M, N, F = x.shape
    ego_b = np.broadcast_to(np.asarray(ego, np.float64)[:, None, :], (E, M, ego.shape[1]))
    return np.concatenate([ego_b, x.reshape(E, M, N * F)], axis=2).astype(np.float32)


def qpf_observation(ego: np.ndarray, s: BeliefState) -> np.ndarray:
    """QPF input (E, ParticleLayout.dim) float32: ego, sorted particle states, weights."""
    x = particle_states(s, sort=True)
    E = x.shape[0]
    return np.concatenate(
        [np.asarray(ego, np.float64), x.reshape(E, -1), np.exp(s.logw)], axis=1
    ).astype(np.float32)
