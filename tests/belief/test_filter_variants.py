"""The filter's options (Alg. 4 read literally, another IDM exponent, yield_release "never",
nominal car parameters, a high switch probability) give the same update on the numpy path, the
numba kernel and the per-particle reference, with ego cleared in some environments."""

from __future__ import annotations

import numpy as np
import pytest

from tram.belief import FilterParams, associate, draw_noise, update_numpy
from tram.belief.particle_filter import BeliefState
from tram.belief.reference import update_reference
from tram.sim import rng as crng
from tram.sim.layout import split_observation
from tram.sim.paper_d.vector_env import IntersectionVecEnv

try:
    from tram.belief.kernel_numba import update_numba
except ImportError:  # pragma: no cover
    update_numba = None

VARIANTS = [
    {"carry_weights": False},
    {"delta": 3.0},
    {"yield_release": "never"},
    {"car_params": "nominal", "resample_on_new_car": False},
    {"xi": 0.5, "sigma_a": 0.5},
]


def _steps(E: int, n: int, seed: int):
    env = IntersectionVecEnv({"n_cars": 3}, E, seed=seed)
    obs, info = env.reset()
    g = np.random.default_rng(seed)
    for _ in range(n):
        _, cars = split_observation(obs, env.layout)
        yield cars.astype(np.float64), info["car_id"].copy(), info["car_mask"]
        obs, *_, info = env.step(g.integers(0, 2, E))


@pytest.mark.parametrize("variant", VARIANTS)
def test_variant_matches_the_reference(variant):
    prm = FilterParams(n_particles=12, resample_threshold=9.0, **variant)
    impls = [update_numpy] + ([update_numba] if update_numba and prm.delta == 4.0 else [])
    E, N = 3, 4
    s = BeliefState.empty(E, prm.n_particles, N)
    keys = crng.episode_key(5, np.arange(E))
    cleared = np.array([True, False, True])  # the filter's release rule sees ego cleared here
    for t, (cars, ids, mask) in enumerate(_steps(E, 6, seed=2)):
        _, _, new = associate(s.ids, ids, mask)
        noise = draw_noise(keys, np.full(E, t), s.present, new, prm.n_particles)
        s.ego_cleared[:] = cleared
        args = (s, cars[..., 0], cars[..., 1], ids, mask, cleared, noise, prm)
        ref = update_reference(*args)
        for impl in impls:
            out = impl(*args)
            for k, x in out.as_dict().items():
                y = ref.as_dict()[k]
                if x.dtype.kind == "f":
                    np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9, err_msg=f"{impl} {k}")
                else:
                    np.testing.assert_array_equal(x, y, err_msg=f"{impl} {k}")
        s = ref
    assert (s.ids >= 0).any()
