"""Particle filter (Paper D sec. 3.2, Algorithms 3-4): convergence, weights, masks, Alg. 3, and
agreement of the numpy path, the numba kernel and the per-particle reference."""

from __future__ import annotations

import numpy as np
import pytest

from tram.belief import (
    FilterParams,
    ParticleFilter,
    associate,
    draw_noise,
    intention_marginal,
    update_numpy,
)
from tram.belief import streams as pf_streams
from tram.belief.particle_filter import BeliefState, predict, systematic_indices
from tram.belief.reference import update_reference
from tram.sim import rng as crng
from tram.sim.layout import split_observation
from tram.sim.paper_d.vector_env import IntersectionVecEnv

try:
    from tram.belief.kernel_numba import update_numba
except ImportError:  # pragma: no cover
    update_numba = None

BACKENDS = ["numpy"] + (["numba"] if update_numba is not None else [])
EGO_FAR = np.array([[60.0, 50.0, 5.0, 0.0]])  # ego far from the zone (never cleared)
KEYS = crng.episode_key(0, np.arange(8))


def true_track(yld: bool, steps: int, p0=30.0, v0=5.0, vdes=5.0, ab=2.0, prm=FilterParams()):
    """Noise-free trajectory of one car under the prediction model (one particle)."""
    p, v = np.array([[[p0]]]), np.array([[[v0]]])
    out = [(p0, v0)]
    for _ in range(steps):
        p, v = predict(
            p,
            v,
            np.array([[[yld]]]),
            np.array([[[1.0 / vdes]]]),
            np.array([[[1.0 / (2 * np.sqrt(prm.a_max * ab))]]]),
            np.array([[True]]),
            np.array([False]),
            np.zeros((1, 1, 1)),
            prm,
        )
        out.append((float(p[0, 0, 0]), float(v[0, 0, 0])))
    return out


def run_scripted(track, backend, seed, prm=None):
    prm = (prm or FilterParams()).replace(backend=backend)
    rng = np.random.default_rng(seed)
    pf = ParticleFilter(prm, 1, 2, seed=seed)
    out = []
    for p, v in track:
        cars = np.array(
            [
                [
                    [
                        p + prm.sigma_p * rng.standard_normal(),
                        v + prm.sigma_v * rng.standard_normal(),
                    ],
                    [-1.0, -1.0],
                ]
            ]
        )
        pf.update(cars, np.array([[7, -1]]), np.array([[True, False]]), EGO_FAR)
        out.append(pf.marginal()[0, 0])
    return np.array(out)


@pytest.mark.parametrize("backend", BACKENDS)
def test_converges_to_yield_and_take_way(backend):
    yield_track = true_track(True, 9)  # decelerates to a stop before the line
    go_track = true_track(False, 9)  # cruises at its desired speed
    assert yield_track[-1][1] < 0.1 and go_track[-1][1] > 4.9
    # P(yield) over the last four observations (xi = 5 % keeps re-injecting the other intention)
    p_y = np.mean([run_scripted(yield_track, backend, s)[-4:] for s in range(5)])
    p_g = np.mean([run_scripted(go_track, backend, s)[-4:] for s in range(5)])
    assert p_y > 0.85, p_y  # an uninformative filter stays at 0.5
    assert p_g < 0.15, p_g


@pytest.mark.parametrize("backend", BACKENDS)
def test_weights_stay_normalised_with_an_impossible_observation(backend):
    prm = FilterParams(backend=backend)
    pf = ParticleFilter(prm, 2, 2, seed=0)
    ids, mask = np.array([[3, 4], [5, -1]]), np.array([[True, True], [True, False]])
    cars = np.array([[[30.0, 5.0], [40.0, 4.0]], [[20.0, 3.0], [-1.0, -1.0]]])
    ego = np.repeat(EGO_FAR, 2, axis=0)
    pf.update(cars, ids, mask, ego)
    far = cars.copy()
    far[:, 0, 0] = 5000.0  # thousands of sigma away from every particle
    for c in (far, cars, far):
        s = pf.update(c, ids, mask, ego)
        w = np.exp(s.logw)
        assert np.isfinite(s.logw).all() and np.isfinite(s.p).all() and np.isfinite(s.v).all()
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
        assert ((s.ess >= 1.0 - 1e-9) & (s.ess <= prm.n_particles + 1e-9)).all()
        m = pf.marginal()
        assert np.isfinite(m[mask]).all() and np.isnan(m[~mask]).all()
    assert s.resampled.all()  # the far observation leaves ESS ~ 1 < 75


def test_resampling_only_below_threshold():
    prm = FilterParams(backend="numpy", resample_on_new_car=False)
    s = BeliefState.empty(2, prm.n_particles, 1)
    s.ids[:] = 1
    s.p[:] = np.linspace(20, 40, prm.n_particles)[None, :, None]
    s.v[:] = 5.0
    s.k_ab[:] = 0.3
    s.inv_vdes[:] = 0.2
    noise = draw_noise(
        KEYS[:2], np.zeros(2, np.int64), s.present, np.zeros((2, 1), bool), prm.n_particles
    )
    noise.accel[:] = 0.0
    noise.flip_u[:] = 1.0
    # env 0 sees the middle of the cloud with a huge sigma (flat weights), env 1 a sharp point
    p_hat = np.array([[20.0], [20.0]])
    wide = update_numpy(
        s,
        p_hat,
        np.array([[5.0], [5.0]]),
        np.array([[1], [1]]),
        np.ones((2, 1), bool),
        np.zeros(2, bool),
        noise,
        prm.replace(sigma_p=1e6, sigma_v=1e6),
    )
    assert not wide.resampled.any() and (wide.ess > 99.9).all()
    sharp = update_numpy(
        s,
        p_hat,
        np.array([[5.0], [5.0]]),
        np.array([[1], [1]]),
        np.ones((2, 1), bool),
        np.zeros(2, bool),
        noise,
        prm,
    )
    assert sharp.resampled.all() and np.allclose(np.exp(sharp.logw), 1 / prm.n_particles)


def test_systematic_indices():
    w = np.array([[0.5, 0.25, 0.25, 0.0], [0.0, 0.0, 0.0, 1.0], [0.25] * 4])
    idx = systematic_indices(w, np.array([0.1, 0.7, 0.5]))
    assert idx.tolist() == [[0, 0, 1, 2], [3, 3, 3, 3], [0, 1, 2, 3]]


@pytest.mark.parametrize("backend", BACKENDS)
def test_masked_cars_never_influence_weights(backend):
    prm = FilterParams(backend=backend)
    ids = np.array([[3, 4, 9, -1]])
    ego = EGO_FAR
    runs = []
    for garbage in (-1.0, 123.0):
        pf = ParticleFilter(prm, 1, 4, seed=1)
        for t in range(4):
            cars = np.array(
                [
                    [
                        [30.0 - 8 * t, 5.0],
                        [40.0 - 9 * t, 4.5],
                        [garbage, garbage],
                        [garbage, 2 * garbage],
                    ]
                ]
            )
            mask = np.array([[True, True, False, False]])  # slot 2 has an id but is masked out
            pf.update(cars, ids, mask, ego)
        runs.append(pf.state)
    a, b = runs
    np.testing.assert_array_equal(a.logw, b.logw)
    np.testing.assert_array_equal(a.p, b.p)
    assert (a.ids[0, 2:] == -1).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_new_cars_start_at_exactly_half_yield(backend):
    prm = FilterParams(backend=backend)
    pf = ParticleFilter(prm, 1, 3, seed=2)
    ego = EGO_FAR
    pf.update(
        np.array([[[20.0, 5.0], [30.0, 5.0], [-1, -1]]]),
        np.array([[1, 2, -1]]),
        np.array([[True, True, False]]),
        ego,
    )
    np.testing.assert_allclose(pf.marginal()[0, :2], 0.5, atol=1e-12)
    # independent between cars that appear together (not the same half of the particles)
    assert (pf.state.yld[0, :, 0] != pf.state.yld[0, :, 1]).any()
    for t in range(1, 4):  # the first two cars become informative
        pf.update(
            np.array([[[20.0 - 2 * t, 5.0 - t], [30.0 - 10 * t, 5.0], [-1, -1]]]),
            np.array([[1, 2, -1]]),
            np.array([[True, True, False]]),
            ego,
        )
    assert abs(pf.marginal()[0, 0] - 0.5) > 0.2
    pf.update(
        np.array([[[14.0, 2.0], [0.0, 5.0], [50.0, 4.0]]]),
        np.array([[1, 2, 8]]),
        np.array([[True, True, True]]),
        ego,
    )
    assert pf.state.ids[0, 2] == 8 and pf.state.age[0, 2] == 0 and pf.state.age[0, 0] == 4
    assert pf.marginal()[0, 2] == pytest.approx(0.5, abs=1e-12)
    p = pf.state.p[0, :, 2]
    assert (
        abs(p.mean() - 50.0) < 4 * prm.sigma_p / np.sqrt(prm.n_particles) + 1e-9
        and 1.0 < p.std() < 3.0
    )


def test_association_follows_ids_across_slots():
    ids = np.array([[5, 6, -1]])
    src, known, new = associate(ids, np.array([[6, 9, 5]]), np.array([[True, True, True]]))
    assert src[0, 0] == 1 and src[0, 2] == 0
    assert known.tolist() == [[True, False, True]] and new.tolist() == [[False, True, False]]


def _env_steps(E, steps, seed):
    env = IntersectionVecEnv(None, E, seed=seed)
    obs, info = env.reset()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        ego, cars = split_observation(obs, env.layout)
        out.append(
            (
                ego.astype(np.float64),
                cars.astype(np.float64),
                info["car_id"].copy(),
                info["car_mask"].copy(),
            )
        )
        obs, _, term, trunc, info = env.step(rng.integers(0, 2, E))
    return out


@pytest.mark.parametrize("fast", BACKENDS)
def test_vectorised_matches_per_particle_reference(fast):
    prm = FilterParams(n_particles=24, resample_threshold=18, backend="numpy")
    impl = update_numpy if fast == "numpy" else update_numba
    E, N = 3, 4
    s = BeliefState.empty(E, prm.n_particles, N)
    keys = crng.episode_key(11, np.arange(E))
    for t, (ego, cars, ids, mask) in enumerate(_env_steps(E, 10, seed=4)):
        _, _, new = associate(s.ids, ids, mask)
        noise = draw_noise(keys, np.full(E, t), s.present, new, prm.n_particles)
        args = (s, cars[..., 0], cars[..., 1], ids, mask, ego[:, 1] <= prm.zone_exit, noise, prm)
        a, b = impl(*args), update_reference(*args)
        for k, x in a.as_dict().items():
            y = b.as_dict()[k]
            if x.dtype.kind == "f":
                np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9, err_msg=k)
            else:
                np.testing.assert_array_equal(x, y, err_msg=k)
        s = a
    assert s.resampled.any() and (s.ids >= 0).any()


def test_numba_matches_numpy_at_scale():
    if update_numba is None:  # pragma: no cover
        pytest.skip("numba not installed")
    prm = FilterParams()
    E, N = 64, 4
    s = BeliefState.empty(E, prm.n_particles, N)
    keys = crng.episode_key(3, np.arange(E))
    for t, (ego, cars, ids, mask) in enumerate(_env_steps(E, 8, seed=9)):
        _, _, new = associate(s.ids, ids, mask)
        noise = draw_noise(keys, np.full(E, t), s.present, new, prm.n_particles)
        args = (s, cars[..., 0], cars[..., 1], ids, mask, ego[:, 1] <= prm.zone_exit, noise, prm)
        a, b = update_numpy(*args), update_numba(*args)
        np.testing.assert_allclose(a.p, b.p, atol=1e-8)
        np.testing.assert_allclose(a.logw, b.logw, atol=1e-8)
        np.testing.assert_array_equal(a.yld, b.yld)
        s = a
    np.testing.assert_allclose(
        intention_marginal(a)[a.present], intention_marginal(b)[b.present], atol=1e-9
    )


def test_filter_params_validation_and_env_copy():
    from tram.sim.paper_d.params import IntersectionParams

    with pytest.raises(ValueError, match="bogus"):
        FilterParams.from_dict({"bogus": 1})
    with pytest.raises(ValueError):
        FilterParams(n_particles=10)  # threshold 75 > M
    fp = FilterParams.from_env(IntersectionParams(sigma_p=3.0, dt_physics=0.5), xi=0.1)
    assert fp.sigma_p == 3.0 and fp.n_substeps == 4 and fp.xi == 0.1 and fp.n_particles == 100


# --- counter-based noise: a function of (seed, episode, step, particle, car) only -------------


def _noise_case(E, seed=3):
    g = np.random.default_rng(seed)
    keys = crng.episode_key(seed, g.integers(0, 1000, E))
    steps = g.integers(0, 60, E)
    present = g.random((E, 4)) < 0.7
    new = g.random((E, 4)) < 0.2
    return keys, steps, present, new


def test_noise_is_the_counter_rng_at_documented_coordinates():
    keys, steps, present, new = _noise_case(5)
    M, H = 12, 2
    nz = draw_noise(keys, steps, present, new, M)
    for e, m, n in [(0, 0, 0), (1, 5, 1), (2, 11, 2), (3, 7, 3), (4, 3, 2)]:
        k, a, b = int(keys[e]), int(steps[e]), m * H + n // 2
        u = crng.uniform32_pair_scalar(k, pf_streams.T_PF_FLIP, a, b)[n % 2]
        z = crng.normal_pair_icdf_scalar(k, pf_streams.T_PF_ACCEL, a, b)[n % 2]
        assert nz.flip_u[e, m, n] == (np.float32(u) if present[e, n] else 0.0)
        assert nz.accel[e, m, n] == (np.float32(z) if present[e, n] else 0.0)
        assert nz.resample_u[e] == crng.uniform_scalar(k, pf_streams.T_PF_RESAMPLE, a, 0)
    rows = [(int(e), int(n)) for e, n in zip(*np.nonzero(new))]
    assert nz.init.shape == (len(rows), M, 5)
    for r, (e, n) in enumerate(rows):
        k, a = int(keys[e]), int(steps[e])
        for m in (0, M - 1):
            b = m * 4 + n
            np.testing.assert_allclose(
                nz.init[r, m, :2],
                crng.normal_pair_icdf_scalar(k, pf_streams.T_PF_INIT_PV, a, b),
                rtol=1e-15,
                atol=1e-15,
            )
            assert nz.init[r, m, 2] == crng.uniform_scalar(k, pf_streams.T_PF_INIT_VDES, a, b)
            assert nz.init[r, m, 3] == crng.uniform_scalar(k, pf_streams.T_PF_INIT_AB, a, b)
            assert nz.init[r, m, 4] == crng.uniform_scalar(k, pf_streams.T_PF_INIT_ORDER, a, b)


def test_noise_statistics():
    keys, steps, _, _ = _noise_case(400)
    nz = draw_noise(keys, steps, np.ones((400, 4), bool), np.ones((400, 4), bool), 100)
    z = nz.accel.astype(np.float64).ravel()
    assert (
        abs(z.mean()) < 0.01
        and abs(z.std() - 1.0) < 0.01
        and abs((np.abs(z) > 1.96).mean() - 0.05) < 0.003
    )
    u = nz.flip_u.ravel()
    assert abs(u.mean() - 0.5) < 0.005 and abs((u < 0.05).mean() - 0.05) < 0.002
    assert abs(nz.init[..., :2].std() - 1.0) < 0.01 and abs(nz.init[..., 2:].mean() - 0.5) < 0.005
    assert abs(np.corrcoef(nz.accel[:, :, 0].ravel(), nz.accel[:, :, 1].ravel())[0, 1]) < 0.01
    assert abs(np.corrcoef(nz.init[..., 0].ravel(), nz.init[..., 1].ravel())[0, 1]) < 0.01


def test_normal_icdf_is_as241():
    import statistics

    u = np.concatenate(
        [np.random.default_rng(0).random(3000) * (1 - 2**-32) + 2**-33, [2**-33, 1 - 2**-33]]
    )
    nd = statistics.NormalDist()
    np.testing.assert_allclose(
        crng.normal_icdf(u), [nd.inv_cdf(x) for x in u], rtol=1e-13, atol=1e-13
    )
    assert [crng.normal_icdf_scalar(x) for x in u[:300]] == crng.normal_icdf(u[:300]).tolist()


@pytest.mark.skipif(update_numba is None, reason="numba not installed")
def test_numba_noise_matches_numpy():
    from tram.belief.kernel_numba import draw_noise_numba

    for E in (1, 37):
        keys, steps, present, new = _noise_case(E, seed=E)
        a, b = (
            draw_noise(keys, steps, present, new, 50),
            draw_noise_numba(keys, steps, present, new, 50),
        )
        np.testing.assert_array_equal(a.flip_u, b.flip_u)
        np.testing.assert_array_equal(a.resample_u, b.resample_u)
        np.testing.assert_allclose(a.accel, b.accel, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(a.init, b.init, rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(a.init[..., 2:], b.init[..., 2:])


@pytest.mark.parametrize("backend", BACKENDS)
def test_filter_does_not_depend_on_batch_composition(backend):
    """Slots running the same episodes give bit-identical beliefs in a batch of 6, alone, or in
    another order, and `take` continues the slots' streams."""
    prm = FilterParams(backend=backend, n_particles=40, resample_threshold=30)
    E = 6
    seq = _env_steps(E, 9, seed=2)
    episodes = np.arange(100, 100 + E)

    def run(rows):
        pf = ParticleFilter(prm, len(rows), 4, seed=5)
        pf.reset(episode=episodes[rows])
        for ego, cars, ids, mask in seq:
            pf.update(cars[rows], ids[rows], mask[rows], ego[rows], episode=episodes[rows])
        return pf

    full = run(np.arange(E))
    assert full.steps.tolist() == [len(seq)] * E and full.state.resampled.any()
    for rows in (np.array([4]), np.array([5, 2, 0])):
        part = run(rows).state
        for k, x in part.as_dict().items():
            np.testing.assert_array_equal(
                x, full.state.as_dict()[k][rows], err_msg=f"{k} rows {rows}"
            )
    # the episode index, not the slot, picks the stream; a new episode restarts at step 0
    other = ParticleFilter(prm, 1, 4, seed=5)
    other.reset(episode=np.array([7]))
    ego, cars, ids, mask = seq[0]
    assert not np.array_equal(
        other.update(cars[:1], ids[:1], mask[:1], ego[:1]).p, run(np.array([0])).state.p
    )
    # take() continues the streams of its slots
    sub = full.take(np.array([1, 3]))
    ego, cars, ids, mask = seq[-1]
    a = sub.update(cars[[1, 3]], ids[[1, 3]], mask[[1, 3]], ego[[1, 3]])
    b = full.update(cars, ids, mask, ego)
    np.testing.assert_array_equal(a.p, b.p[[1, 3]])
    np.testing.assert_array_equal(a.logw, b.logw[[1, 3]])


def test_filter_episode_bookkeeping():
    pf = ParticleFilter(
        FilterParams(backend="numpy", n_particles=20, resample_threshold=15), 3, 2, seed=1
    )
    assert pf.episode.tolist() == [0, 1, 2]
    cars = np.array([[[30.0, 5.0], [-1.0, -1.0]]] * 3)
    ids, mask, ego = (
        np.array([[1, -1]] * 3),
        np.array([[True, False]] * 3),
        np.repeat(EGO_FAR, 3, axis=0),
    )
    pf.update(cars, ids, mask, ego)
    pf.update(cars, ids, mask, ego, episode=np.array([0, 9, 2]))  # slot 1 moved to episode 9
    assert pf.steps.tolist() == [2, 1, 2] and pf.episode.tolist() == [0, 9, 2]
    assert (pf.keys == crng.episode_key(1, np.array([0, 9, 2]))).all()
    pf.reset(np.array([True, False, True]))  # no indices: fresh ones in slot order
    assert pf.episode.tolist() == [10, 9, 11] and pf.steps.tolist() == [0, 1, 0]
    pf.reset(np.array([False, True, False]), episode=np.array([-5, 4, -5]))
    assert (
        pf.episode.tolist() == [10, 4, 11]
        and pf.steps.tolist() == [0, 0, 0]
        and not pf.state.present[1].any()
    )
    pf.seed = 2
    assert (pf.keys == crng.episode_key(2, np.array([10, 4, 11]))).all()
