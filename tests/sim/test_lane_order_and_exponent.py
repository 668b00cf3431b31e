"""Lane order on ties and a non-default IDM exponent, by hand and against the per-env reference."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import (
    IntersectionParams,
    IntersectionSim,
    IntersectionVecEnv,
    Outcome,
    ReferenceVecEnv,
)

ONE = {"n_cars": 2, "dt_decision": 0.25, "dt_physics": 0.25}


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_equal_positions_the_lower_slot_leads(backend):
    # Two take-way cars at p = 20 m, v = 5 = v_des: car 0 is ahead (ties go by slot), so it
    # drives on the free road (a = 0, v' = 5); car 1 follows at gap max(20 - 20 - 4, eps) = eps
    # and brakes at the limit: v' = 5 - 9 * 0.25 = 2.75.
    prm = IntersectionParams(**ONE)
    sim = IntersectionSim(prm, 1, seed=1, backend=backend)
    sim.reset_slots([0], [0])
    s = sim.state
    s.ego_p[0], s.ego_v[0] = 60.0, 0.0
    s.alive[0], s.p[0], s.v[0], s.vdes[0], s.ab[0], s.yld[0] = True, 20.0, 5.0, 5.0, 2.0, False
    sim.step(np.array([1]))
    assert sim.state.v[0].tolist() == pytest.approx([5.0, 2.75])
    assert sim.state.p[0].tolist() == pytest.approx([20.0 - 1.25, 20.0 - 0.125 * 7.75])


@pytest.mark.parametrize("seed", [0, 1])
def test_delta_three_matches_the_reference(seed, all_backends):
    # IDM exponent 3 takes the x**delta branch (delta = 4 is two squarings)
    prm = IntersectionParams(delta=3.0, n_cars=3)
    E = 4
    ref = ReferenceVecEnv(prm, E, seed=seed)
    envs = [IntersectionVecEnv(prm, E, seed=seed, backend=b) for b in all_backends]
    r_obs, _ = ref.reset()
    for e in envs:
        np.testing.assert_allclose(e.reset()[0], r_obs, rtol=1e-6, atol=1e-5)
    g = np.random.default_rng(seed)
    for _ in range(25):
        act = (g.random(E) < 0.35).astype(np.int64)
        r_obs, r_rew, _, _, r_info = ref.step(act)
        for e in envs:
            _, rew, _, _, info = e.step(act)
            np.testing.assert_array_equal(info["outcome"], r_info["outcome"])
            np.testing.assert_allclose(rew, r_rew)
            np.testing.assert_allclose(
                info["oracle_obs"], r_info["oracle_obs"], rtol=1e-6, atol=1e-5
            )
    # and delta = 3 is not delta = 4: the same episodes end elsewhere
    other = IntersectionVecEnv(prm.replace(delta=4.0), E, seed=seed)
    other.reset()
    g = np.random.default_rng(seed)
    for _ in range(25):
        _, _, _, _, info4 = other.step((g.random(E) < 0.35).astype(np.int64))
    assert not np.allclose(info4["oracle_obs"], r_info["oracle_obs"])


REFERENCE_VARIANTS = [
    ({"respawn_delay_min": 1.0, "respawn_delay_max": 2.5}, "observed"),
    ({"yield_release": "never", "deadlock_rule": "any_yielder"}, "observed"),
    ({"deadlock_rule": "near_yielder", "deadlock_distance": 8.0}, "oracle"),
    ({"yield_release": "ego_cleared", "deadlock_rule": "any_yielder"}, "true"),
]


@pytest.mark.parametrize("overrides, observation", REFERENCE_VARIANTS)
def test_rule_variants_match_the_reference(overrides, observation, all_backends):
    # envs 0-2 always yield (ego stops: safe stops and deadlocks after T_stop), envs 3-5 act
    # at random; every backend must give the reference's outcomes and observations
    prm = IntersectionParams(n_cars=3, **overrides)
    E = 6
    ref = ReferenceVecEnv(prm, E, seed=5, observation=observation)
    envs = [
        IntersectionVecEnv(prm, E, seed=5, observation=observation, backend=b) for b in all_backends
    ]
    r_obs, _ = ref.reset()
    for e in envs:
        np.testing.assert_allclose(e.reset()[0], r_obs, rtol=1e-6, atol=1e-5)
    g = np.random.default_rng(5)
    seen = set()
    for _ in range(40):
        act = np.where(np.arange(E) < 3, 1, (g.random(E) < 0.35).astype(np.int64))
        r_obs, r_rew, r_term, r_trunc, r_info = ref.step(act)
        seen |= set(r_info["outcome"].tolist())
        for e in envs:
            obs, rew, term, trunc, info = e.step(act)
            np.testing.assert_array_equal(info["outcome"], r_info["outcome"])
            np.testing.assert_array_equal(term, r_term)
            np.testing.assert_array_equal(trunc, r_trunc)
            np.testing.assert_allclose(rew, r_rew)
            np.testing.assert_allclose(obs, r_obs, rtol=1e-6, atol=1e-5)
            np.testing.assert_allclose(
                info["oracle_obs"], r_info["oracle_obs"], rtol=1e-6, atol=1e-5
            )
    assert seen & {Outcome.SAFE_STOP, Outcome.DEADLOCK}, seen  # the stop rules were exercised
