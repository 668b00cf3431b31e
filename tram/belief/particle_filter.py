"""Joint particle filter over the crossing cars' (p, v, intention), Paper D section 3.2.

A batch of E environments is filtered at once. Each environment keeps N car *tracks* (one per
observation slot) and M joint particles (eq. D.15): arrays of shape (E, M, N) hold every
particle's position p, velocity v and intention (yield = True, take way = False), plus the
car's desired speed and IDM alpha_b that the prediction model needs and the observation does
not give (see `FilterParams.car_params`). Joint weights are kept as normalised log weights
(E, M).

One update (Algorithm 4) for every environment, given the new observation o':

    switch     each particle-car flips its intention with probability xi          (l. 7-8)
    predict    IDM by intention: yield = D.9 against the stop line, take way =
               D.10 free road, both with the D.9 interaction term of the car ahead
               in the same particle; N(0, sigma_a^2) acceleration noise; the
               simulator's physics substeps                                        (l. 9-10)
    associate  tracks follow cars by `car_id` into the new slot order; cars that
               left are dropped, cars seen for the first time are new
    weight     Gaussian likelihood of (p_hat, v_hat) per car (D.13-D.14), product
               over cars (D.18), in log space                                      (l. 12-15)
    normalise  weights sum to 1; effective sample size ESS = 1 / sum w^2          (l. 16-18)
    resample   systematic resampling where ESS < M_threshold (or a car is new)    (l. 19-21)
    initialise new cars around their first observation, half take way, half
               yield (Algorithm 3)

All randomness of a step is drawn up front into a `StepNoise` (see `draw_noise`), so the numpy
path below, the numba kernel (kernel_numba.py) and the per-particle loop of reference.py give
the same result for the same noise. The noise comes from the simulator's counter-based RNG
(tram/sim/rng.py) keyed by (filter seed, episode index, decision step, particle, car), so an
episode's belief does not depend on the batch size or the slot that ran it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tram.sim import rng
from tram.sim.idm import idm_free_pre, idm_interaction_pre
from tram.sim.paper_d.dynamics import leaders

from . import streams
from .params import FilterParams
from .state import BeliefState, StepNoise, noise_pairs

ABSENT = -1.0  # feature value of an absent car slot (as in the observation)


def associate(ids: np.ndarray, car_id: np.ndarray, car_mask: np.ndarray):
    """Match the new observation slots to the tracks by car id.

    Returns src (E, N) int64: the old slot of the car now in slot n (0 where none), known
    (E, N) bool: the car was tracked before, new (E, N) bool: present and seen first now.
    """
    car_id = np.where(car_mask, car_id, -2)  # never equal to an empty track's -1
    eq = (car_id[:, :, None] == ids[:, None, :]) & (ids[:, None, :] >= 0)
    known = eq.any(axis=2)
    src = np.where(known, eq.argmax(axis=2), 0).astype(np.int64)
    return src, known, car_mask & ~known


def draw_noise(
    keys: np.ndarray, steps: np.ndarray, present: np.ndarray, new: np.ndarray, n_particles: int
) -> StepNoise:
    """The random numbers of one update from the counter RNG (tram/sim/rng.py), numpy.

    keys (E,) uint64: each slot's stream key (`rng.episode_key(filter seed, episode index)`);
    steps (E,) int64: the update's decision step within the episode (0 = first observation);
    present (E, N) bool: the tracks before the update; new (E, N) bool: the new cars (`associate`).
    Every variate is a function of (key, tag, step, coordinate) only, so an episode draws the
    same numbers whatever the batch size or slot that runs it:

        flip_u[m, n]      T_PF_FLIP,   b = m H + n // 2, high / low 32 bits for even / odd n
        accel[m, n]       T_PF_ACCEL,  b = m H + n // 2, normal of the high / low half for even / odd n
        resample_u        T_PF_RESAMPLE, b = 0
        init (car n)      T_PF_INIT_PV (z_p, z_v pair), _VDES, _AB, _ORDER, b = m N + n

    with H = ceil(N / 2); normals by inversion (`rng.normal_pair_icdf`, AS241). flip_u and
    accel are 0 where no car is tracked (never read there). The numba twin
    (kernel_numba.draw_noise_numba) gives the same uniforms bit for bit and the same normals
    to rounding.
    """
    keys = np.asarray(keys, np.uint64)
    steps = np.asarray(steps, np.int64)
    present = np.asarray(present, bool)
    E, N = present.shape
    M, H = int(n_particles), noise_pairs(N)
    k, a, b = keys[:, None], steps[:, None], np.arange(M * H, dtype=np.uint64)[None, :]
    u_hi, u_lo = rng.uniform32_pair(k, streams.T_PF_FLIP, a, b)
    z_c, z_s = rng.normal_pair_icdf(k, streams.T_PF_ACCEL, a, b)
    pres = present[:, None, :]
    flip_u = np.stack([u_hi, u_lo], axis=2).reshape(E, M, 2 * H)[:, :, :N]
    accel = np.stack([z_c, z_s], axis=2).reshape(E, M, 2 * H)[:, :, :N]
    e, n = np.nonzero(np.asarray(new, bool))
    init = np.empty((e.size, M, 5))
    if e.size:
        k, a = keys[e][:, None], steps[e][:, None]
        b = np.arange(M, dtype=np.uint64)[None, :] * np.uint64(N) + n.astype(np.uint64)[:, None]
        init[:, :, 0], init[:, :, 1] = rng.normal_pair_icdf(k, streams.T_PF_INIT_PV, a, b)
        init[:, :, 2] = rng.uniform(k, streams.T_PF_INIT_VDES, a, b)
        init[:, :, 3] = rng.uniform(k, streams.T_PF_INIT_AB, a, b)
        init[:, :, 4] = rng.uniform(k, streams.T_PF_INIT_ORDER, a, b)
    return StepNoise(
        flip_u=np.where(pres, flip_u, 0.0).astype(np.float32),
        accel=np.where(pres, accel, 0.0).astype(np.float32),
        resample_u=rng.uniform(keys, streams.T_PF_RESAMPLE, steps, 0).reshape(E),
        init=init,
    )


# --- the steps of Algorithm 4 (numpy, batched) ----------------------------------------------


def switch_intentions(
    yld: np.ndarray, present: np.ndarray, flip_u: np.ndarray, prm: FilterParams
) -> np.ndarray:
    """Alg. 4 lines 7-8: each present particle-car flips its intention with probability xi."""
    return yld ^ (present[:, None, :] & (flip_u < np.float64(prm.xi)))


def particle_accelerations(
    p, v, yld, inv_vdes, k_ab, present, ego_cleared, prm: FilterParams
) -> np.ndarray:
    """Prediction-model acceleration of every particle-car, (E, M, N) (Alg. 4 line 9).

    Take way: D.10 + the D.9 term of the car ahead in the same particle (= D.8). Yield: D.9
    against the stop line (d = p, v_leader = 0), min with the leader term (sec. 3.1); a
    yielding particle drives on once ego cleared the zone (yield_release = "ego_cleared").
    The leader is the nearest present car ahead *in the particle* (ties by slot, as the
    simulator). Floored at -b_max like the simulator's IDM.
    """
    E, M, N = p.shape
    L, eps = prm.car_length, prm.gap_eps
    pf, alive = (
        p.reshape(E * M, N),
        np.broadcast_to(present[:, None, :], (E, M, N)).reshape(E * M, N),
    )
    lead, has_lead = leaders(pf, alive, alive)
    lead, has_lead = lead.reshape(E, M, N), has_lead.reshape(E, M, N)
    lp = np.take_along_axis(p, lead, axis=2)
    lv = np.take_along_axis(v, lead, axis=2)
    k = k_ab
    a_free = idm_free_pre(v, inv_vdes, prm.a_max, prm.delta)
    a_lead = np.where(
        has_lead,
        idm_interaction_pre(
            v, v - lv, np.maximum(p - lp - L, eps), prm.a_max, k, prm.d0, prm.T_gap
        ),
        0.0,
    )
    a_stop = idm_interaction_pre(v, v, np.maximum(p, eps), prm.a_max, k, prm.d0, prm.T_gap)
    a_yield = np.where(has_lead, np.minimum(a_stop, a_lead), a_stop)
    yielding = yld
    if prm.yield_release == "ego_cleared":
        yielding = yld & ~ego_cleared[:, None, None]
    a = np.where(yielding, a_yield, a_free + a_lead)
    return np.maximum(a, -prm.b_max)


def predict(p, v, yld, inv_vdes, k_ab, present, ego_cleared, accel_noise, prm: FilterParams):
    """Alg. 4 lines 9-10 over one decision step: `n_substeps` substeps of the simulator's
    integration (v' = max(v + a dt, 0), p' = p - (v + v') dt / 2, eq. D.7), with the particle's
    acceleration noise sigma_a * accel_noise held over the decision step. Absent slots keep
    their values. Returns (p, v)."""
    dt = prm.dt_physics
    noise = prm.sigma_a * np.asarray(accel_noise, np.float64)
    pres = present[:, None, :]
    for _ in range(prm.n_substeps):
        a = particle_accelerations(p, v, yld, inv_vdes, k_ab, present, ego_cleared, prm) + noise
        v1 = np.maximum(v + a * dt, 0.0)
        p1 = p - 0.5 * (v + v1) * dt
        p, v = np.where(pres, p1, p), np.where(pres, v1, v)
    return p, v


def log_likelihood(p, v, p_hat, v_hat, known, prm: FilterParams) -> np.ndarray:
    """Log of eq. D.18 up to a constant: sum over known cars of the Gaussian sensor model
    (D.13-D.14) of each particle, (E, M)."""
    zp = (p - p_hat[:, None, :]) / prm.sigma_p
    zv = (v - v_hat[:, None, :]) / prm.sigma_v
    ll = -0.5 * (zp * zp + zv * zv)
    return np.where(known[:, None, :], ll, 0.0).sum(axis=2)


def normalise(logw: np.ndarray):
    """Alg. 4 lines 16-18 in log space: (normalised logw, weights, ESS (E,)). Never NaN for
    finite input: the largest weight is exp(0) = 1 before normalisation."""
    mx = logw.max(axis=1, keepdims=True)
    w = np.exp(logw - mx)
    s = w.sum(axis=1, keepdims=True)
    logw = logw - (mx + np.log(s))
    w = w / s
    return logw, w, 1.0 / (w * w).sum(axis=1)


def systematic_indices(w: np.ndarray, u0: np.ndarray) -> np.ndarray:
    """Systematic resampling (Gordon 1993; Kitagawa 1996) of every row of w (E, M): particle
    k takes the index i with cum[i-1] <= (u0 + k) / M < cum[i]. One searchsorted per row, so
    a row's indices do not depend on the other rows (batch size, slot)."""
    E, M = w.shape
    cum = np.cumsum(w, axis=1)
    cum[:, -1] = 1.0
    u = (u0[:, None] + np.arange(M)[None, :]) / M
    idx = np.empty((E, M), np.int64)
    for e in range(E):
        idx[e] = np.searchsorted(cum[e], u[e], side="right")
    return np.minimum(idx, M - 1)


def init_new_cars(
    s: BeliefState, new: np.ndarray, p_hat, v_hat, car_id, init: np.ndarray, prm: FilterParams
) -> None:
    """Algorithm 3 for every new car, in place: p ~ N(p_hat, sigma_p^2), v ~ N(v_hat, sigma_v^2)
    (floored at 0), M - n_take_way of the particles yield (prior_yield; Alg. 3's half at 0.5);
    desired speed and alpha_b drawn from their Table 2 ranges (or nominal).

    Alg. 3 gives particles m <= M/2 take way. Applied to several cars that appear together (every
    episode start) that would put all of them in the same intention in each joint particle, so
    the take-way particles of each car are a random subset (the rank of u_order), independent
    between cars; each car still starts at exactly its prior."""
    e, n = np.nonzero(new)
    if e.size == 0:
        return
    s.p[e, :, n] = p_hat[e, n][:, None] + prm.sigma_p * init[:, :, 0]
    s.v[e, :, n] = np.maximum(v_hat[e, n][:, None] + prm.sigma_v * init[:, :, 1], 0.0)
    rank = np.argsort(np.argsort(init[:, :, 4], axis=1, kind="stable"), axis=1, kind="stable")
    s.yld[e, :, n] = rank >= prm.n_take_way
    if prm.car_params == "sampled":
        vdes = prm.v_desired_min + (prm.v_desired_max - prm.v_desired_min) * init[:, :, 2]
        ab = prm.alpha_b_min + (prm.alpha_b_max - prm.alpha_b_min) * init[:, :, 3]
    else:
        vdes, ab = (
            np.full(init.shape[:2], prm.v_desired_nominal),
            np.full(init.shape[:2], prm.alpha_b_nominal),
        )
    s.inv_vdes[e, :, n] = 1.0 / vdes
    s.k_ab[e, :, n] = 1.0 / (2.0 * np.sqrt(prm.a_max * ab))
    s.ids[e, n] = car_id[e, n]
    s.age[e, n] = 0


def update_numpy(
    s: BeliefState, p_hat, v_hat, car_id, car_mask, ego_cleared, noise: StepNoise, prm: FilterParams
) -> BeliefState:
    """One Algorithm-4 update of every environment (numpy path). Returns a new state."""
    M = s.p.shape[1]
    present = s.present
    # --- switch + predict on the previous slot layout (Alg. 4 lines 7-10) ---
    yld = switch_intentions(s.yld, present, noise.flip_u, prm)
    p, v = predict(s.p, s.v, yld, s.inv_vdes, s.k_ab, present, s.ego_cleared, noise.accel, prm)
    # --- associate: tracks follow their car into the new slot order ---
    src, known, new = associate(s.ids, car_id, car_mask)
    g = lambda a: np.take_along_axis(a, src[:, None, :], axis=2)  # noqa: E731
    k3 = known[:, None, :]
    n = BeliefState(
        ids=np.where(known, car_id, -1),
        age=np.where(known, np.take_along_axis(s.age, src, axis=1) + 1, 0),
        p=np.where(k3, g(p), 0.0),
        v=np.where(k3, g(v), 0.0),
        yld=np.where(k3, g(yld), False),
        inv_vdes=np.where(k3, g(s.inv_vdes), 1.0),
        k_ab=np.where(k3, g(s.k_ab), 1.0),
        logw=s.logw,
        ess=s.ess,
        resampled=s.resampled,
        ego_cleared=np.asarray(ego_cleared, bool).copy(),
    )
    # --- weight, normalise, ESS (Alg. 4 lines 12-18) ---
    ll = log_likelihood(n.p, n.v, p_hat, v_hat, known, prm)
    n.logw, w, n.ess = normalise(ll + s.logw if prm.carry_weights else ll)
    # --- resample where ESS < M_threshold (lines 19-21), and before new cars join ---
    need = n.ess < prm.resample_threshold
    if prm.resample_on_new_car:
        need = need | new.any(axis=1)
    n.resampled = need
    if need.any():
        rows = np.nonzero(need)[0]
        idx = systematic_indices(w[rows], noise.resample_u[rows])[:, :, None]
        for name in ("p", "v", "yld", "inv_vdes", "k_ab"):
            a = getattr(n, name)
            a[rows] = np.take_along_axis(a[rows], idx, axis=1)
        n.logw[rows] = -np.log(M)
    # --- new cars (Algorithm 3) ---
    init_new_cars(n, new, p_hat, v_hat, car_id, noise.init, prm)
    return n


# --- read-outs ------------------------------------------------------------------------------


def intention_marginal(s: BeliefState) -> np.ndarray:
    """Eq. D.19: P(yield) of every tracked car, sum_m w_m [zeta_m = yield], (E, N); NaN where absent."""
    w = np.exp(s.logw)
    # sum over m along a contiguous last axis: the same summation order for every row, so a
    # slot's marginal does not depend on the batch it is in (einsum's loop order can)
    x = np.ascontiguousarray(np.where(s.yld, w[:, :, None], 0.0).transpose(0, 2, 1))
    p_yield = x.sum(axis=2)
    return np.where(s.present, np.clip(p_yield, 0.0, 1.0), np.nan)


def particle_states(s: BeliefState, sort: bool = True) -> np.ndarray:
    """Every particle as an oracle-style car block (E, M, N, 4) = [p, v, zeta_tw, zeta_yd]
    (eq. D.11), absent slots -1. `sort`: slots nearest first by the particle's own positions,
    as the oracle observation sorts by true position."""
    E, M, N = s.p.shape
    yd = s.yld.astype(np.float64)
    x = np.stack([s.p, s.v, 1.0 - yd, yd], axis=3)
    pres = np.broadcast_to(s.present[:, None, :], (E, M, N))
    x = np.where(pres[..., None], x, ABSENT)
    if sort:
        order = np.argsort(np.where(pres, s.p, np.inf), axis=2, kind="stable")
        x = np.take_along_axis(x, order[..., None], axis=2)
    return x


# --- stateful convenience wrapper -----------------------------------------------------------


def _resolve_backend(backend: str, delta: float = 4.0) -> str:
    """The simulator's rule, except that "auto" keeps numpy unless delta = 4 (the kernel's
    exponent)."""
    from tram.sim.backend import resolve_backend

    if backend == "auto" and delta != 4.0:
        return "numpy"
    return resolve_backend(backend, "tram.belief.kernel_numba")


def episode_of(info: dict[str, Any] | None) -> np.ndarray | None:
    """The episode index of every slot's *current* observation from a tram vector env's info
    (info["next_episode_index"], aligned with the returned observation; else
    info["episode_index"]), None when the info has neither."""
    if not info:
        return None
    for key in ("next_episode_index", "episode_index"):
        if key in info:
            return np.asarray(info[key], np.int64)
    return None


class ParticleFilter:
    """The particle filters of E environments, with counter-based noise per episode.

    `update(obs_cars, car_id, car_mask, ego, episode)` takes the observed car block (E, N, 2) =
    [p_hat, v_hat], the ids and presence mask from the environment's info, the ego features
    (E, 4) and optionally the episode index each slot is running; `update_from(obs, info,
    layout)` unpacks them from a flat observation and the info.

    Random numbers: slot e draws from the stream `rng.episode_key(seed, episode[e])` at
    coordinate `steps[e]` (updates since the episode's first observation; see `draw_noise`),
    so an episode gives the same belief whatever the batch size or the slot it runs in. A slot
    whose episode index changes (or that is `reset`) restarts at step 0. Without episode indices
    slot e runs "episode" e and `reset` without `episode` moves it to fresh indices, numbered
    in slot order after the last one used, as the simulator numbers its episodes.
    """

    def __init__(
        self, params: FilterParams | None = None, num_envs: int = 1, n_cars: int = 4, seed: int = 0
    ):
        self.params = params or FilterParams()
        self.num_envs, self.n_cars = int(num_envs), int(n_cars)
        self.n_particles = self.params.n_particles
        self.state = BeliefState.empty(self.num_envs, self.n_particles, self.n_cars)
        self.episode = np.arange(self.num_envs, dtype=np.int64)
        self.steps = np.zeros(self.num_envs, np.int64)
        self._next_episode = self.num_envs
        self.seed = int(seed)
        self.backend = _resolve_backend(self.params.backend, self.params.delta)
        if self.backend == "numba":
            from .kernel_numba import draw_noise_numba, update_numba

            self._update, self._draw = update_numba, draw_noise_numba
        else:
            self._update, self._draw = update_numpy, draw_noise

    @property
    def seed(self) -> int:
        return self._seed

    @seed.setter
    def seed(self, value: int) -> None:
        self._seed = int(value)
        self.keys = rng.episode_key(self._seed, self.episode)

    def _set_episodes(self, mask: np.ndarray, episode: np.ndarray) -> None:
        """Slots in `mask` run `episode` (E,) from now on, from step 0."""
        if mask.any():
            self.episode[mask] = episode[mask]
            self.keys[mask] = rng.episode_key(self._seed, self.episode[mask])
            self.steps[mask] = 0
            self._next_episode = max(self._next_episode, int(self.episode.max()) + 1)

    def reset(self, mask: np.ndarray | None = None, episode: np.ndarray | None = None) -> None:
        """Forget the cars of the environments in `mask` (all when None); they start the episodes
        `episode` (E,) (indices of every slot, read where `mask`), or fresh indices when None."""
        mask = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)
        self.state.clear(mask)
        if episode is None:
            episode = np.zeros(self.num_envs, np.int64)
            episode[mask] = self._next_episode + np.arange(int(mask.sum()))
        self._set_episodes(mask, np.asarray(episode, np.int64).reshape(self.num_envs))
        self.steps[mask] = 0

    def update(
        self,
        cars: np.ndarray,
        car_id: np.ndarray,
        car_mask: np.ndarray,
        ego: np.ndarray,
        episode: np.ndarray | None = None,
    ) -> BeliefState:
        cars = np.asarray(cars, np.float64)
        car_id = np.asarray(car_id, np.int64)
        car_mask = np.asarray(car_mask, bool)
        if episode is not None:
            episode = np.asarray(episode, np.int64).reshape(self.num_envs)
            self._set_episodes(episode != self.episode, episode)
        ego_cleared = np.asarray(ego, np.float64)[:, 1] <= self.params.zone_exit
        _, _, new = associate(self.state.ids, car_id, car_mask)
        noise = self._draw(self.keys, self.steps, self.state.present, new, self.n_particles)
        self.state = self._update(
            self.state,
            cars[..., 0],
            cars[..., 1],
            car_id,
            car_mask,
            ego_cleared,
            noise,
            self.params,
        )
        self.steps += 1
        return self.state

    def update_from(self, obs: np.ndarray, info: dict[str, Any], layout) -> BeliefState:
        """Update from a flat observed observation (D.12) and the environment's info (car ids,
        mask and, where given, the episode indices)."""
        from tram.sim.layout import split_observation

        ego, cars = split_observation(np.asarray(obs), layout)
        return self.update(cars[..., :2], info["car_id"], info["car_mask"], ego, episode_of(info))

    def take(self, idx: np.ndarray) -> ParticleFilter:
        """A filter over the environments `idx` (copied state; the slots' episodes and steps, so
        it continues their random streams)."""
        idx = np.asarray(idx)
        pf = ParticleFilter.__new__(ParticleFilter)
        pf.params, pf.n_cars, pf.n_particles = self.params, self.n_cars, self.n_particles
        pf.num_envs = int(idx.size)
        pf.state = self.state.take(idx)
        pf.episode, pf.steps = self.episode[idx].copy(), self.steps[idx].copy()
        pf._next_episode = self._next_episode
        pf._seed, pf.keys = self._seed, self.keys[idx].copy()
        pf.backend, pf._update, pf._draw = self.backend, self._update, self._draw
        return pf

    # read-outs
    def marginal(self) -> np.ndarray:
        """P(yield) per car (E, N), NaN where no car (eq. D.19)."""
        return intention_marginal(self.state)

    def weights(self) -> np.ndarray:
        return self.state.weights()

    def particle_states(self, sort: bool = True) -> np.ndarray:
        return particle_states(self.state, sort)
