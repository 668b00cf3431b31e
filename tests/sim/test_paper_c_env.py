"""Paper C env: observation invariants, traffic statistics, outcomes under scripted policies,
rewards, seeding, the per-env reference, gymnasium API, the env kind and the ood_speed override."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tram.contract.envs import env_kinds
from tram.plugins.paper_c import PAPER_C_ID
from tram.sim.paper_c import (
    PaperCEnv,
    PaperCOutcome,
    PaperCParams,
    PaperCReferenceVecEnv,
    PaperCVecEnv,
    layout,
)

P = PaperCParams()
FALLBACK = P.fallback_action
CAR_F = 6


def split(obs):
    return obs[:, :3], obs[:, 3:].reshape(obs.shape[0], P.n_obs_cars, CAR_F)


def rollout(env, policy, n_steps, seed=None):
    """Run `policy(obs, info)`; per finished episode (outcome, time, return, steps, fallback,
    sum of the rewards returned along the episode)."""
    obs, info = env.reset(seed=seed)
    E = env.num_envs
    acc = np.zeros(E)
    finished = {}
    for _ in range(n_steps):
        obs, rew, term, trunc, info = env.step(policy(obs, info))
        acc += rew
        done = info["outcome"] != 0
        assert np.array_equal(done, term | trunc)
        for i in np.flatnonzero(done):
            ep = int(info["episode_index"][i])
            assert ep not in finished
            finished[ep] = (
                int(info["outcome"][i]),
                float(info["episode_time"][i]),
                float(info["episode_return"][i]),
                int(info["episode_steps"][i]),
                int(info["episode_values"]["fallback_steps"][i]),
                float(acc[i]),
            )
        acc[done] = 0.0
    return finished, obs, info


def random_learner(E, seed=0, high=6):
    g = np.random.default_rng(seed)
    return lambda obs, info: g.integers(0, high, E)


def test_observation_normalised_empty_slots_and_masks():
    E = 32
    env = PaperCVecEnv(P, E, seed=5)
    obs, info = env.reset()
    n_cars = info["car_mask"].sum(axis=1)
    pol = random_learner(E)
    for _ in range(60):
        assert obs.dtype == np.float32 and obs.shape == (E, 3 + CAR_F * P.n_obs_cars)
        assert (obs >= -1).all() and (obs <= 1).all()
        _ego, cars = split(obs)
        mask = info["car_mask"]
        assert (cars[~mask] == -1.0).all()
        assert (cars[mask] != -1.0).any(axis=1).all()
        assert np.array_equal(info["action_mask"][:, :2], np.ones((E, 2), bool))
        assert np.array_equal(info["action_mask"][:, 2:], mask)
        assert np.array_equal(info["stopping"] >= 0, mask)
        # constant flow: an episode keeps its N cars (slots are never emptied)
        same = ~info["new_episode"]
        assert np.array_equal(mask.sum(axis=1)[same], n_cars[same])
        n_cars = mask.sum(axis=1)
        obs, _, _, _, info = env.step(pol(obs, info))
    assert env.observation_space.contains(obs)


def test_traffic_statistics_at_reset():
    env = PaperCVecEnv(P, 4000, seed=1, observation="raw")
    obs, info = env.reset()
    n = info["car_mask"].sum(axis=1)
    assert set(np.unique(n)) == {1, 2, 3, 4}
    assert 0.45 < info["bidirectional"].mean() < 0.55
    stopping = info["stopping"][info["car_mask"]]
    assert abs(stopping.mean() - 0.25) < 0.015  # about 10,000 cars: 3.5 sigma
    ego, cars = split(obs)
    s = env.sim.state
    assert (ego[:, 1] == P.ego_v0).all()
    pe_c = cars[:, 0, 1]  # ego's distance to the crossing point of lane 0 or 1
    first = pe_c - s.lane[:, 0] * P.lane_width
    assert (first >= 50 - 1e-6).all() and (first <= 60 + 1e-6).all()
    p_c = cars[..., 3][info["car_mask"]]
    assert p_c.min() >= 10 - 1e-6 and p_c.max() <= 55 + 1e-6
    v = cars[..., 4][info["car_mask"]]
    assert v.min() >= 8 and v.max() <= 12
    assert (s.lane[~info["bidirectional"]] == 0).all()
    # "car 1" is the nearest at the start
    pc = np.where(info["car_mask"], cars[..., 3], 1e9)
    assert (np.diff(pc, axis=1)[info["car_mask"][:, 1:]] >= 0).all()


def test_take_way_reaches_goal_or_collides_and_give_way_times_out():
    E = 64
    fin, _, _ = rollout(PaperCVecEnv(P, E, seed=2), lambda o, i: np.zeros(E, int), 40)
    outs = {o for o, *_ in fin.values()}
    assert outs == {PaperCOutcome.GOAL, PaperCOutcome.COLLISION}
    for out, t, ret, _steps, _, _ in fin.values():
        assert 0 < t < P.time_limit
        assert ret == pytest.approx(1.0 if out == PaperCOutcome.GOAL else -1.0, abs=0.05)
    env = PaperCVecEnv(P, 8, seed=2)
    obs, info = env.reset()
    for _ in range(80):
        obs, _rew, term, trunc, info = env.step(np.ones(8, int))
    assert trunc.all() and not term.any()
    assert (info["outcome"] == PaperCOutcome.TIMEOUT).all()
    assert np.allclose(info["episode_time"], P.time_limit) and (info["episode_steps"] == 80).all()
    assert not np.array_equal(info["final_obs"], obs)  # the next episode already started
    assert (info["next_episode_index"] == np.arange(8, 16)).all()


def test_jerk_rewards_of_an_episode_sum_within_minus_one_and_zero():
    E = 48
    fin, _, _ = rollout(PaperCVecEnv(P, E, seed=4), random_learner(E, 1), 200)
    assert len(fin) > 60
    terminal = {
        PaperCOutcome.GOAL: P.r_goal,
        PaperCOutcome.COLLISION: P.r_collision,
        PaperCOutcome.TIMEOUT: 0.0,
    }
    for out, _, ret, _, fb, acc in fin.values():
        assert acc == pytest.approx(ret, abs=1e-12) and fb == 0
        jerk = ret - terminal[out]
        assert -1.0 <= jerk < 0.0


def test_fallback_action_is_applied_and_reported_per_episode():
    E = 16
    g = np.random.default_rng(3)
    counts = np.zeros(E, int)
    env = PaperCVecEnv(P, E, seed=6)
    env.reset()
    seen = 0
    for _ in range(120):
        use = g.random(E) < 0.3
        _obs, _, _, _, info = env.step(np.where(use, FALLBACK, 0))
        counts += use
        done = info["outcome"] != 0
        assert np.array_equal(info["episode_values"]["fallback_steps"][done], counts[done])
        seen += int((counts[done] > 0).sum())
        counts[done] = 0
    assert seen > 10
    with pytest.raises(ValueError, match="fallback"):
        env.step(np.full(E, FALLBACK + 1))


def obs_rule(obs, info):
    """Deterministic policy of the observation only: give way while a car is near its
    crossing point and ego is close to it, else take way."""
    _ego, cars = split(obs)
    moving = cars[..., 4] > 0.5 / 20
    near = info["car_mask"] & moving & (np.abs(cars[..., 3]) < 12 / 80) & (cars[..., 1] < 20 / 80)
    return near.any(axis=1).astype(np.int64)


def test_episodes_do_not_depend_on_batch_size_or_slot():
    runs = [
        rollout(PaperCVecEnv(P, E, seed=9), obs_rule, steps)[0]
        for E, steps in ((1, 300), (3, 150), (8, 80))
    ]
    common = set(runs[0]) & set(runs[1]) & set(runs[2])
    assert len(common) >= 5
    for ep in common:
        assert runs[0][ep] == runs[1][ep] == runs[2][ep]
    other = rollout(PaperCVecEnv(P, 8, seed=10), obs_rule, 80)[0]
    assert any(other.get(ep) != runs[2][ep] for ep in runs[2])


@pytest.mark.parametrize(
    "overrides, observation",
    [
        ({}, "observed"),
        ({"slot_order": "distance", "give_way_zone": "first"}, "observed"),
        ({"substep_pattern": [6], "redraw_stop_on_respawn": False, "ood_speed": 14.0}, "raw"),
    ],
)
def test_vector_env_equals_per_env_reference(overrides, observation, backend):
    prm = P.replace(**overrides)
    E = 6
    vec = PaperCVecEnv(prm, E, seed=7, observation=observation, backend=backend)
    assert vec.sim.backend == backend
    ref = PaperCReferenceVecEnv(prm, E, seed=7, observation=observation)
    o1, i1 = vec.reset()
    o2, i2 = ref.reset()
    assert np.array_equal(o1, o2) and np.array_equal(i1["car_mask"], i2["car_mask"])
    g = np.random.default_rng(0)
    n_done = 0
    for _ in range(250):
        a = g.integers(0, FALLBACK + 1, E)
        o1, r1, te1, tr1, i1 = vec.step(a)
        o2, r2, te2, tr2, i2 = ref.step(a)
        assert np.array_equal(o1, o2)
        assert np.array_equal(r1, r2)
        assert np.array_equal(te1, te2) and np.array_equal(tr1, tr2)
        for k in ("outcome", "episode_index", "episode_time", "episode_return", "fallback_steps"):
            assert np.array_equal(i1[k], i2[k]), k
        for i in np.flatnonzero(i1["outcome"] != 0):
            assert np.array_equal(i1["final_obs"][i], np.asarray(i2["final_obs"][i], np.float32))
            n_done += 1
    assert n_done >= 10


def test_backends_give_bit_identical_states(all_backends):
    if len(all_backends) < 2:
        pytest.skip("numba not installed")
    envs = [PaperCVecEnv(P, 32, seed=12, backend=b) for b in all_backends]
    for env in envs:
        env.reset()
    g = np.random.default_rng(2)
    for _ in range(200):
        a = g.integers(0, FALLBACK + 1, 32)
        outs = [env.step(a) for env in envs]
        assert np.array_equal(outs[0][0], outs[1][0]) and np.array_equal(outs[0][1], outs[1][1])
        for k, x in envs[0].sim.state.as_dict().items():
            assert np.array_equal(x, getattr(envs[1].sim.state, k)), k


def test_single_env_check_env_and_equal_to_the_vector_env():
    env = PaperCEnv(seed=3)
    check_env(env, skip_render_check=True)
    vec = PaperCVecEnv(P, 1, seed=3)
    obs_v, _ = vec.reset()
    obs_s, info_s = env.reset(seed=3)
    assert np.array_equal(obs_s, obs_v[0]) and info_s["episode_index"] == 0
    g = np.random.default_rng(1)
    for _ in range(150):
        a = int(g.integers(0, FALLBACK + 1))
        obs_s, r_s, te_s, tr_s, info_s = env.step(a)
        obs_v, r_v, te_v, tr_v, info_v = vec.step([a])
        assert r_s == r_v[0] and te_s == te_v[0] and tr_s == tr_v[0]
        assert info_s["outcome"] == info_v["outcome"][0]
        if te_s or tr_s:
            assert np.array_equal(obs_s, info_v["final_obs"][0])
            assert info_s["outcome_label"] in ("goal", "collision", "timeout")
            obs_s, _ = env.reset()
        assert np.array_equal(obs_s, obs_v[0])


def test_slot_orders():
    E = 16
    for order in ("fixed", "distance"):
        env = PaperCVecEnv(P.replace(slot_order=order), E, seed=8, observation="raw")
        obs, info = env.reset()
        for _ in range(30):
            prev, prev_info = obs, info
            obs, _, _, _, info = env.step(np.zeros(E, int))
            mask = info["car_mask"]
            p_c = split(obs)[1][..., 3]
            if order == "distance":
                key = np.where(mask, p_c, 1e9)
                assert (np.diff(key, axis=1)[mask[:, 1:]] >= 0).all()
            else:  # each slot keeps its car: positions move by at most one step's travel
                keep = ~info["new_episode"][:, None] & mask & (split(prev)[1][..., 3] > -15)
                step = split(prev)[1][..., 3] - p_c
                assert ((step >= -1e-4) & (step <= 12 * 0.28 + 1e-4))[keep].all()
                assert np.array_equal(prev_info["car_mask"][keep], mask[keep])


def test_ood_speed_fixes_every_cars_desired_speed():
    prm = P.with_ood_speed(16.0)
    env = PaperCVecEnv(prm, 200, seed=1, observation="raw")
    obs, info = env.reset()
    s = env.sim.state
    assert (s.vdes[s.alive] == 16.0).all()
    assert (split(obs)[1][..., 4][info["car_mask"]] == 16.0).all()
    for _ in range(8):
        env.step(np.zeros(200, int))
    s = env.sim.state
    free = s.alive & ~s.stop
    assert s.v[s.alive].max() <= 16.0 + 1e-9 and (s.v[free] > 15.0).mean() > 0.5
    for bad in (9.9, 20.5):
        with pytest.raises(ValueError, match=r"\[10, 20\] m/s"):
            P.with_ood_speed(bad)
        with pytest.raises(ValueError, match=r"\[10, 20\]"):
            PaperCParams(ood_speed=bad)
    kind = env_kinds()["paperC"]
    params = kind.apply_overrides(kind.resolve({}), {"ood_speed": 12.5})
    assert params["ood_speed"] == 12.5
    with pytest.raises(ValueError, match=r"\[10, 20\]"):
        kind.apply_overrides(kind.resolve({}), {"ood_speed": 25})


def test_env_kind_and_gymnasium_ids():
    kind = env_kinds()["paperC"]
    params = kind.resolve({"p_bidirectional": 1.0})
    assert params["p_bidirectional"] == 1.0 and params["substep_pattern"] == [6, 6, 6, 7]
    with pytest.raises(ValueError, match="valid keys"):
        kind.resolve({"n_cars": 3})
    assert kind.outcomes.label([1, 2, 5]) == ["goal", "collision", "timeout"]
    assert kind.outcomes.success == ("goal",) and "timeout" not in kind.outcomes.terminal
    assert kind.layout(params, "observed") == layout(PaperCParams(**params))
    assert kind.episode_values == ("fallback_steps",)
    vec = kind.make_vec(params, 4, 0, "observed")
    _, info = vec.reset()
    assert info["bidirectional"].all()
    env = gym.make(PAPER_C_ID)
    assert env.reset(seed=0)[0].shape == (27,) and env.action_space.n == 6
    vec = gym.make_vec(PAPER_C_ID, num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(vec, PaperCVecEnv) and vec.reset(seed=0)[0].shape == (5, 27)


def test_params_validation():
    with pytest.raises(ValueError, match="unknown PaperCParams key"):
        PaperCParams.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="substep_pattern"):
        PaperCParams(substep_pattern=[6, 0])
    with pytest.raises(ValueError, match="slot_order"):
        PaperCParams(slot_order="random")
    assert PaperCParams.from_dict(P.to_dict()) == P
    assert P.limit_substeps == 500 and sum(P.substep_pattern) * P.dt_physics == pytest.approx(1.0)
