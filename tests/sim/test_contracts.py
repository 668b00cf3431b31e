"""Contracts the simulator's callers rely on: the default backend runs the numba kernels, the
gymnasium ids register with their entry points, lazy names resolve, and every output keeps its
dtype (the per-env reference included, since the equivalence tests compare against it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tram.sim
from tram.plugins.paper_d import OVERTAKE_ID
from tram.sim import (
    IntersectionEnv,
    IntersectionParams,
    IntersectionSim,
    IntersectionVecEnv,
    Outcome,
    ReferenceVecEnv,
    registration,
)

P = IntersectionParams(n_cars=2)


def test_default_backend_calls_the_kernels_and_numpy_does_not(monkeypatch):
    kn = pytest.importorskip("tram.sim.paper_d.kernel_numba")
    calls = []
    for name in ("decision_step_numba", "reset_slots_numba", "observe_numba"):
        fn = getattr(kn, name)
        monkeypatch.setattr(
            kn, name, lambda *a, _f=fn, _n=name, **k: calls.append(_n) or _f(*a, **k)
        )
    for backend, expect in (
        ("auto", {"decision_step_numba", "reset_slots_numba", "observe_numba"}),
        ("numpy", set()),
    ):
        calls.clear()
        sim = IntersectionSim(P, 2, backend=backend)
        sim.reset_slots([0, 1], [0, 1])
        sim.step(np.array([0, 1]))
        sim.observe()
        assert set(calls) == expect, backend


def test_kernel_step_returns_a_bool_spawn_mask_and_keeps_the_input_unless_inplace():
    kn = pytest.importorskip("tram.sim.paper_d.kernel_numba")
    sim = IntersectionSim(P, 3, seed=2)
    sim.reset_slots([0, 1, 2], [0, 1, 2])
    before = sim.state.copy()
    s, out, _, spawned = kn.decision_step_numba(sim.state, np.array([0, 1, 0]), P)
    assert spawned.dtype == bool and spawned.shape == (3, 2) and not spawned.any()
    np.testing.assert_array_equal(sim.state.ego_p, before.ego_p)  # a copy was stepped
    assert not np.array_equal(s.ego_p, before.ego_p) and out.dtype == np.int8
    s2, *_ = kn.decision_step_numba(sim.state, np.array([0, 1, 0]), P, inplace=True)
    assert s2 is sim.state and np.array_equal(sim.state.ego_p, s.ego_p)


def test_oracle_mode_returns_two_arrays_not_one():
    # the default backend copies; the numpy path returns one array twice (no caller writes it)
    pytest.importorskip("tram.sim.paper_d.kernel_numba")
    sim = IntersectionSim(P, 2, observation="oracle")
    sim.reset_slots([0, 1], [0, 1])
    obs, oracle, *_ = sim.observe()
    np.testing.assert_array_equal(obs, oracle)
    assert not np.shares_memory(obs, oracle)  # a caller may write one without the other


def test_register_adds_every_id_with_its_entry_points(monkeypatch):
    saved = {e.id: gym.registry.pop(e.id) for e in registration.env_ids() if e.id in gym.registry}
    try:
        registration.register()
        for e in registration.env_ids():
            spec = gym.registry[e.id]
            assert (spec.id, spec.entry_point, spec.vector_entry_point) == (
                e.id,
                e.entry_point,
                e.vector_entry_point,
            )
            assert spec.kwargs == e.kwargs and spec.kwargs is not e.kwargs  # a copy
        assert gym.registry[OVERTAKE_ID].kwargs == {"params": {"overtake": True}}
        registration.register()  # idempotent
    finally:
        gym.registry.update(saved)


def test_lazy_names_resolve_and_unknown_names_raise(monkeypatch):
    from tram.sim.paper_d import core

    monkeypatch.delitem(tram.sim.__dict__, "IntersectionSim", raising=False)
    assert tram.sim.IntersectionSim is core.IntersectionSim
    with pytest.raises(AttributeError, match="module 'tram.sim' has no attribute 'Nope'"):
        tram.sim.Nope  # noqa: B018


def test_reference_outputs_have_the_vector_envs_dtypes_and_flags():
    prm = IntersectionParams(n_cars=2, time_limit=4.0)
    ref, vec = ReferenceVecEnv(prm, 3, seed=1), IntersectionVecEnv(prm, 3, seed=1)
    r_obs, r_info = ref.reset()
    v_obs, v_info = vec.reset()
    assert r_obs.dtype == v_obs.dtype == np.float32
    assert r_info["oracle_obs"].dtype == np.float32 and r_info["car_id"].dtype == np.int64
    np.testing.assert_allclose(r_info["oracle_obs"], v_info["oracle_obs"], rtol=1e-6, atol=1e-5)
    np.testing.assert_array_equal(r_info["car_id"], v_info["car_id"])
    for _ in range(2):  # always yield: the 4 s limit truncates every episode at step 2
        r = ref.step(np.ones(3, np.int64))
        v = vec.step(np.ones(3, np.int64))
    for k in (2, 3):  # terminated, truncated
        np.testing.assert_array_equal(r[k], v[k])
    assert r[3].all() and not r[2].any()
    assert r[0].dtype == np.float32 and r[4]["car_id"].dtype == np.int64
    assert r[4]["episode_index"].dtype == np.int64 and r[4]["oracle_obs"].dtype == np.float32
    np.testing.assert_array_equal(r[4]["episode_index"], v[4]["episode_index"])


def test_vector_env_counter_continues_from_episode_start():
    prm = IntersectionParams(n_cars=2, time_limit=2.0)  # every episode ends after one step
    env = IntersectionVecEnv(prm, 3, seed=0)
    _, info = env.reset(options={"episode_start": 100})
    assert info["episode_index"].tolist() == [100, 101, 102]
    assert info["episode_steps"].dtype == np.int64 and info["outcome"].dtype == np.int8
    _, _, _, _, info = env.step(np.ones(3, np.int64))
    assert info["episode_index"].tolist() == [100, 101, 102]
    assert info["next_episode_index"].tolist() == [103, 104, 105]
    _, info = env.reset()  # without a seed the counter goes on
    assert info["episode_index"].tolist() == [106, 107, 108]


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_vector_env_refuses_steps_before_reset_and_bad_actions(backend):
    env = IntersectionVecEnv(P, 2, backend=backend)
    with pytest.raises(RuntimeError, match=r"^call reset\(\) before step\(\)$"):
        env.step([0, 0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions must be 0 \(take way\) or 1 \(yield\)$"):
        env.step([0, 2])
    a = env.step(np.array([[1], [0]]))  # any shape with E entries
    b = IntersectionVecEnv(P, 2, backend=backend)
    b.reset(seed=0)
    np.testing.assert_array_equal(a[0], b.step(np.array([1, 0]))[0])


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_reset_info_and_timeout_on_both_backends(backend):
    prm = IntersectionParams(n_cars=2, time_limit=4.0)
    env = IntersectionVecEnv(prm, 2, seed=1, backend=backend)
    _, info = env.reset()
    for key in ("episode_time", "episode_return", "episode_steps"):
        assert (info[key] == 0).all() and info[key].shape == (2,), key
    assert not info["_final_obs"].any() and info["new_episode"].all()
    env.step(np.ones(2, np.int64))
    _, rew, term, trunc, info = env.step(np.ones(2, np.int64))  # always yield: 4 s limit
    assert trunc.all() and not term.any() and (info["outcome"] == Outcome.TIMEOUT).all()
    np.testing.assert_allclose(info["episode_time"], 4.0)
    np.testing.assert_allclose(rew, prm.r_step)


def test_single_env_refuses_a_step_after_the_end():
    env = IntersectionEnv(IntersectionParams(n_cars=1, time_limit=2.0))
    env.reset(seed=0)
    env.step(1)
    with pytest.raises(RuntimeError, match=r"^episode finished: call reset\(\)$"):
        env.step(1)
