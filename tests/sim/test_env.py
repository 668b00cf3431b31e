"""Episodes, seeding, gymnasium API, observation layout and the reference equivalence."""

from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tram.agents.paper_d.scripted import AlwaysYield, TimeGapRule
from tram.sim import (
    INTERSECTION_ID,
    OVERTAKE_ID,
    IntersectionEnv,
    IntersectionParams,
    IntersectionVecEnv,
    Outcome,
    ReferenceVecEnv,
    split_observation,
)
from tram.sim.paper_d.observation import layout_for_mode
from tram.sim.paper_d.params import CLR_ALL_RULES

P = IntersectionParams()


def run(env, policy, n_steps, seed=None):
    obs, info = env.reset(seed=seed)
    finished = {}
    for _ in range(n_steps):
        obs, rew, term, trunc, info = env.step(policy(obs, info))
        done = info["outcome"] != 0
        assert np.array_equal(done, term | trunc)
        for i in np.nonzero(done)[0]:
            ep = int(info["episode_index"][i])
            assert ep not in finished, "an episode finished twice"
            finished[ep] = (
                int(info["outcome"][i]),
                float(info["episode_time"][i]),
                round(float(info["episode_return"][i]), 9),
                int(info["episode_steps"][i]),
            )
    return finished, info


def random_policy(E, seed=0):
    g = np.random.default_rng(seed)
    return lambda obs, info: (g.random(E) < 0.35).astype(np.int64)


def test_one_outcome_per_episode_and_counter(backend):
    E = 16
    env = IntersectionVecEnv(P, E, seed=3, backend=backend)
    finished, info = run(env, random_policy(E), 120)
    assert len(finished) > 50
    idx = sorted(finished)
    # indices are handed out in order: every index below the largest running one finished or runs
    running = set(info["next_episode_index"].tolist())
    assert set(range(max(running) + 1)) == set(idx) | running
    for out, t, ret, steps in finished.values():
        assert out in (1, 2, 3, 4, 5)
        assert 0 < t <= P.time_limit and steps >= 1
        assert ret == pytest.approx(P.r_step * (steps - 1) + [0, 8, -10, 0.4, -0.6, -0.01][out])
    outs = Counter(o for o, *_ in finished.values())
    assert outs[Outcome.GOAL] > 0 and outs[Outcome.COLLISION] > 0


def test_seed_determinism_and_batch_size_independence():
    layout = layout_for_mode("observed")
    agent = TimeGapRule(layout)
    pol = lambda o, i: agent.act(o, i)  # noqa: E731
    a, _ = run(IntersectionVecEnv(P, 7, seed=11, backend="numpy"), pol, 60)
    b, _ = run(IntersectionVecEnv(P, 7, seed=11, backend="numpy"), pol, 60)
    assert a == b
    c, _ = run(IntersectionVecEnv(P, 1, seed=11, backend="numpy"), pol, 150)
    common = set(a) & set(c)
    assert len(common) >= 10
    assert all(a[k] == c[k] for k in common)
    d, _ = run(IntersectionVecEnv(P, 7, seed=12, backend="numpy"), pol, 60)
    assert a != d


def test_single_env_episode_equals_vector_episode():
    v = IntersectionVecEnv(P, 3, seed=5)
    obs_v, _ = v.reset()
    env = IntersectionEnv(P, seed=5)
    for k in range(3):
        obs, info = env.reset(seed=5 if k == 0 else None)
        np.testing.assert_allclose(obs, obs_v[k], rtol=1e-6)
        assert info["episode_index"] == k


#: The rule options of issue 9 (tram/sim/paper_d/params.py), beside the defaults, in the equivalence tests.
RULE_OPTIONS = [
    {"yield_release": "stand_time", "yield_release_time": 2.0, "deadlock_rule": "all_standing"},
    {
        "yield_release": "ego_stopped_or_far",
        "deadlock_rule": "near_yielder",
        "respawn_gap": "d0",
        "respawn_queue": "any",
    },
    {
        "respawn_position": "uniform",
        "respawn_gap": "none",
        "respawn_queue": "any",
        "respawn_delay_max": 1.0,
        "b_max": 1e9,
        "ego_start_min": 0.0,
        "ego_start_max": 1e3,
    },
    # calibration round 3: switching intentions and acceleration noise (Table 2's xi, sigma_a)
    {"intention_switch": 0.3, "accel_noise": 0.5},
    {"intention_switch": 0.2, "yield_release": "stand_time", "overtake": True, "n_cars": 3},
]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    "overrides", [{}, {"overtake": True}, {"n_cars": 2, "respawn_delay_max": 0.5}, *RULE_OPTIONS]
)
def test_vectorised_equals_reference(seed, overrides, all_backends):
    prm = IntersectionParams(**overrides)
    E = 6
    envs = [IntersectionVecEnv(prm, E, seed=seed, backend=b) for b in all_backends]
    ref = ReferenceVecEnv(prm, E, seed=seed)
    obs = [e.reset()[0] for e in envs]
    r_obs, r_info = ref.reset()
    for o in obs:
        np.testing.assert_allclose(o, r_obs, rtol=1e-6, atol=1e-5)
    g = np.random.default_rng(seed)
    n_done = 0
    for _ in range(60):
        act = (g.random(E) < 0.35).astype(np.int64)
        r_obs, r_rew, r_term, r_trunc, r_info = ref.step(act)
        n_done += int((r_info["outcome"] != 0).sum())
        for e in envs:
            obs, rew, term, trunc, info = e.step(act)
            np.testing.assert_array_equal(info["outcome"], r_info["outcome"])
            np.testing.assert_array_equal(info["episode_index"], r_info["episode_index"])
            np.testing.assert_array_equal(info["car_id"], r_info["car_id"])
            np.testing.assert_allclose(info["episode_time"], r_info["episode_time"])
            np.testing.assert_allclose(rew, r_rew)
            np.testing.assert_allclose(obs, r_obs, rtol=1e-6, atol=1e-5)
            np.testing.assert_allclose(
                info["oracle_obs"], r_info["oracle_obs"], rtol=1e-6, atol=1e-5
            )
            for i in np.nonzero(info["outcome"])[0]:
                np.testing.assert_allclose(
                    info["final_obs"][i], r_info["final_obs"][i], rtol=1e-6, atol=1e-5
                )
    assert n_done > 10
    if len(envs) == 2:  # numba and numpy agree bit for bit
        np.testing.assert_array_equal(envs[0].sim.state.p, envs[1].sim.state.p)


#: The rules before issue 9 (scenario preset paperD-easy): yielders wait until ego cleared.
# the deadlock rules compared on the clr-all traffic (3.5 m zone, half the cars yield)
CLR = IntersectionParams(**CLR_ALL_RULES)
EASY = IntersectionParams(**CLR_ALL_RULES, yield_release="ego_cleared", deadlock_rule="any_yielder")


def test_always_yield_never_collides(backend):
    E = 64
    shares = {}
    for name, prm in (("default", CLR), ("easy", EASY)):
        env = IntersectionVecEnv(prm, E, seed=0, backend=backend)
        agent = AlwaysYield(env.layout)
        finished, _ = run(env, lambda o, i: agent.act(o, i), 40)  # noqa: B023
        outs = Counter(o for o, *_ in finished.values())
        assert sum(outs.values()) > 100
        assert set(outs) <= {Outcome.SAFE_STOP, Outcome.DEADLOCK}
        assert outs[Outcome.SAFE_STOP] > 0
        shares[name] = outs[Outcome.DEADLOCK] / sum(outs.values())
    # any standing yielder made a deadlock before issue 9; the thesis's rule (every other car
    # stands and one waits for ego) makes the stops with traffic still moving safe stops
    assert shares["easy"] > 0.6 and shares["default"] < shares["easy"] - 0.15


def test_timeout_is_truncation():
    prm = IntersectionParams(time_limit=4.0, ego_start_min=60.0)
    env = IntersectionVecEnv(prm, 4, seed=0)
    env.reset()
    env.step(np.ones(4, int))
    obs, rew, term, trunc, info = env.step(np.ones(4, int))
    assert trunc.all() and not term.any()
    assert (info["outcome"] == Outcome.TIMEOUT).all()
    assert np.allclose(info["episode_time"], 4.0) and np.allclose(rew, prm.r_step)


def test_respawned_cars_get_new_ids_and_enter_at_p_lim():
    env = IntersectionVecEnv(CLR, 8, seed=2)  # respawn_position = "p_lim"
    agent = AlwaysYield(env.layout)
    obs, info = env.reset()
    known = {}
    new_cars = 0
    for _ in range(12):
        ids_before = set(info["car_id"][info["car_id"] >= 0].tolist())
        obs, _, _, _, info = env.step(agent.act(obs, info))
        _, cars = split_observation(info["oracle_obs"], layout_for_mode("oracle"))
        for i in np.nonzero(~info["new_episode"])[0]:
            for n in np.nonzero(info["car_mask"][i])[0]:
                cid = int(info["car_id"][i, n])
                if cid not in ids_before and (cid & 0xFFFF) > 0:  # a respawned generation
                    new_cars += 1
                    assert CLR.p_lim - 2 * CLR.dt_decision * 7.0 < cars[i, n, 0] <= CLR.p_lim
                known[cid] = int(info["intention"][i, n])
    assert new_cars > 0
    assert len(set(known)) == len(known)


def test_observation_layout_and_info_keys(backend):
    E, N = 5, P.n_obs_cars
    env = IntersectionVecEnv(P, E, seed=0, backend=backend)
    obs, info = env.reset()
    for _ in range(8):
        obs, rew, term, trunc, info = env.step(np.zeros(E, int))
    assert obs.shape == (E, 4 + 2 * N) and obs.dtype == np.float32
    assert info["oracle_obs"].shape == (E, 4 + 4 * N)
    expect = {
        "outcome": (np.int8, (E,)),
        "episode_index": (np.int64, (E,)),
        "episode_time": (np.float64, (E,)),
        "episode_return": (np.float64, (E,)),
        "episode_steps": (np.int64, (E,)),
        "car_mask": (bool, (E, N)),
        "car_id": (np.int64, (E, N)),
        "intention": (np.int8, (E, N)),
        "final_obs": (np.float32, obs.shape),
    }
    for k, (dt, shape) in expect.items():
        assert info[k].dtype == dt and info[k].shape == shape, k
    layout = env.layout
    ego, cars = split_observation(obs, layout)
    assert ego.shape == (E, 4) and cars.shape == (E, N, 2)
    mask = info["car_mask"]
    assert np.all(cars[~mask] == -1.0) and np.all(info["car_id"][~mask] == -1)
    assert np.all(info["intention"][~mask] == -1) and np.all(
        np.isin(info["intention"][mask], [0, 1])
    )
    for i in range(E):  # nearest (observed) first, present slots first
        p = cars[i, mask[i], 0]
        assert np.all(np.diff(p) >= 0)
        assert mask[i].tolist() == sorted(mask[i].tolist(), reverse=True)
    _, ocars = split_observation(info["oracle_obs"], layout_for_mode("oracle"))
    assert np.array_equal(ocars[..., 3][mask] == 1.0, info["intention"][mask] == 1)
    np.testing.assert_allclose(ego[:, 0] - ego[:, 1], P.lane_width + P.goal_distance, rtol=1e-5)
    assert layout.feature_names[:6] == (
        "p_goal",
        "p_int",
        "v_ego",
        "t_stop",
        "car0_p_hat",
        "car0_v_hat",
    )


def test_oracle_observation_mode():
    env = IntersectionVecEnv(P, 3, seed=0, observation="oracle")
    obs, info = env.reset()
    assert obs.shape == (3, 4 + 4 * P.n_obs_cars)
    np.testing.assert_array_equal(obs, info["oracle_obs"])


def test_check_env_single():
    env = IntersectionEnv(P, seed=0)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    total = 0
    while True:
        obs, r, term, trunc, info = env.step(0)
        total += 1
        if term or trunc:
            break
    assert info["outcome"] != 0 and info["outcome_label"] in ("goal", "collision")


def test_gymnasium_registration():
    env = gym.make(INTERSECTION_ID)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4 + 2 * 4,)
    vec = gym.make_vec(INTERSECTION_ID, num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(vec.unwrapped, IntersectionVecEnv) and vec.num_envs == 5
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, info = vec.reset(seed=0)
    assert obs.shape == (5, 12)
    vec.step(np.zeros(5, int))
    over = gym.make_vec(OVERTAKE_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert over.unwrapped.params.overtake
    assert gym.make(OVERTAKE_ID).unwrapped.params.overtake
    dens = gym.make_vec(
        INTERSECTION_ID, num_envs=2, vectorization_mode="vector_entry_point", params={"n_cars": 1}
    )
    assert dens.unwrapped.params.n_cars == 1


def test_final_obs_semantics():
    E = 8
    env = IntersectionVecEnv(P, E, seed=4)
    env.reset()
    for _ in range(30):
        obs, _, term, trunc, info = env.step(np.zeros(E, int))
        done = term | trunc
        assert np.array_equal(info["_final_obs"], done)
        np.testing.assert_array_equal(info["final_obs"][~done], obs[~done])
        assert np.all(obs[done, 3] == 0.0)  # fresh episodes start with t_stop = 0
        assert np.all(info["next_episode_index"][done] > info["episode_index"][done])
    with pytest.raises(ValueError):
        env.step(np.full(E, 2))


@pytest.mark.parametrize("observation", ["observed", "oracle", "true"])
@pytest.mark.parametrize(
    "overrides", [{}, {"overtake": True}, {"n_cars": 2, "respawn_delay_max": 0.5}, *RULE_OPTIONS]
)
def test_numba_observations_bit_identical_to_numpy(observation, overrides, all_backends):
    """The numba observation kernel (noise, slot sort, -1 filling, oracle features) and the
    numpy path agree bit for bit, on every step, for the returned obs and every info array."""
    if "numba" not in all_backends:
        pytest.skip("numba not installed")
    prm = IntersectionParams(**overrides)
    E = 64
    envs = [
        IntersectionVecEnv(prm, E, seed=9, observation=observation, backend=b)
        for b in ("numpy", "numba")
    ]
    keys = (
        "oracle_obs",
        "car_mask",
        "car_id",
        "intention",
        "final_obs",
        "final_oracle_obs",
        "outcome",
        "episode_index",
        "next_episode_index",
    )
    (o0, i0), (o1, i1) = (e.reset() for e in envs)
    np.testing.assert_array_equal(o0, o1)
    for k in keys:
        np.testing.assert_array_equal(i0[k], i1[k], err_msg=k)
    g = np.random.default_rng(1)
    n_done = 0
    for _ in range(80):
        act = (g.random(E) < 0.35).astype(np.int64)
        (o0, r0, _, _, i0), (o1, r1, _, _, i1) = (e.step(act) for e in envs)
        assert o0.dtype == o1.dtype == np.float32
        np.testing.assert_array_equal(o0, o1)
        np.testing.assert_array_equal(r0, r1)
        for k in keys:
            assert i0[k].dtype == i1[k].dtype, k
            np.testing.assert_array_equal(i0[k], i1[k], err_msg=k)
        n_done += int(i0["_final_obs"].sum())
    assert n_done > 20
    for k, a in envs[0].sim.state.as_dict().items():  # every state field, bit for bit
        np.testing.assert_array_equal(a, getattr(envs[1].sim.state, k), err_msg=k)
    # a subset of rows, in any order, as used for the final observations
    idx = np.array([5, 0, 63, 17, 17])
    for a, b in zip(envs[0].sim.observe(idx), envs[1].sim.observe(idx)):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    for a, b in zip(envs[0].sim.observe(np.arange(0)), envs[1].sim.observe(np.arange(0))):
        assert a.shape == b.shape


def test_numba_noise_matches_numpy_noise():
    """Float64 noisy positions and speeds of the numba path equal observation.noisy_cars."""
    pytest.importorskip("numba")
    from tram.sim.paper_d import kernel_numba as kn
    from tram.sim.paper_d.observation import noisy_cars

    env = IntersectionVecEnv(P, 256, seed=2, backend="numba")
    env.reset()
    for _ in range(5):
        env.step(np.zeros(256, int))
    s = env.sim.state
    rows = np.arange(256)
    u1, th = np.empty(s.p.shape), np.empty(s.p.shape)
    kn._noise_uniforms(rows, s.ep_key, s.steps, u1, th)
    from tram.sim import rng
    from tram.sim.paper_d import streams

    h = rng.bits(
        s.ep_key[:, None], streams.T_NOISE, s.steps[:, None], np.arange(s.p.shape[1])[None, :]
    )
    np.testing.assert_array_equal(u1, ((h >> np.uint64(32)).astype(np.float64) + 1.0) * 2.0**-32)
    np.testing.assert_array_equal(
        th, 2.0 * np.pi * ((h & np.uint64(0xFFFFFFFF)).astype(np.float64) * 2.0**-32)
    )
    p_hat, v_hat = noisy_cars(s, P)
    obs, _, mask, *_ = env.sim.observe()
    order = np.argsort(np.where(s.alive, p_hat, np.inf), axis=1, kind="stable")
    for col, x in ((4, p_hat), (5, v_hat)):
        expect = np.where(mask, np.take_along_axis(x, order, axis=1), -1.0).astype(np.float32)
        np.testing.assert_array_equal(obs[:, col::2], expect)
