"""The STG intersection (tram/sim/stg/): the intentions' behaviour (Paper A §6.1, Paper B §4.3,
Fig. 3), the observation's predicted accelerations, invalid actions both ways, outcomes and
rewards (Paper A §6.2), seeding independent of the batch, the double crossing, the scalar
reference, refused parameters, the env kind and the gymnasium ids."""

import gymnasium as gym
import numpy as np
import pytest

from tram.contract.envs import env_kinds
from tram.plugins.paper_a import STG_ID
from tram.sim.layout import split_observation
from tram.sim.stg import STGEnv, STGOutcome, STGParams, STGReferenceVecEnv, STGSim, STGVecEnv
from tram.sim.stg.spawn import ABSENT_P
from tram.sim.stg.state import CAUTIOUS, GIVE_WAY, TAKE_WAY

P = STGParams()
KEEP, STOP, CAR1, CAR2 = 0, 1, 2, 3
DELTA = P.start_distance  # 3.75 m: start of the intersection before the crossing point


def hand_sim(ego_p, ego_v, cars, observation="raw", **changes):
    """One environment with ego and `cars` (dicts: p, v, intention, lane) placed by hand;
    a car's set speed is its speed."""
    prm = P.replace(**changes)
    sim = STGSim(prm, 1, observation=observation)
    sim.reset_slots(np.array([0]), np.array([0]))
    s = sim.state
    s.ego_p[0], s.ego_v[0], s.ego_a[0] = ego_p, ego_v, 0.0
    s.alive[0], s.p[0], s.v[0], s.a[0], s.v_set[0] = False, ABSENT_P, 0.0, 0.0, 0.0
    s.intention[0], s.lane[0] = TAKE_WAY, 0
    for j, c in enumerate(cars):
        s.alive[0, j], s.p[0, j], s.v[0, j], s.v_set[0, j] = True, c["p"], c["v"], c["v"]
        s.intention[0, j], s.lane[0, j] = c.get("intention", TAKE_WAY), c.get("lane", 0)
    return sim


def drive(sim, policy, seconds):
    """Step `policy(t)` for `seconds` (or to the end); rows (t, ego_p, car p, car v, car a,
    outcome, reward) after each decision."""
    rows = []
    for k in range(round(seconds / sim.params.decision_period)):
        out, r = sim.step(np.array([policy(k * sim.params.decision_period)]))
        s = sim.state
        rows.append((k, s.ego_p[0], s.p[0, 0], s.v[0, 0], s.a[0, 0], int(out[0]), float(r[0])))
        if out[0]:
            break
    return np.array(rows)


# --- the intentions (Paper B Fig. 3: every car from 12 m/s towards the same crossing) ------
def test_take_way_keeps_its_set_speed_whatever_ego_does():
    sim = hand_sim(40.0, 10.0, [{"p": 30.0, "v": 12.0, "intention": TAKE_WAY}])
    path = drive(sim, lambda t: STOP, 8.0)  # ego waits at the intersection
    np.testing.assert_array_equal(path[:, 3], 12.0)
    assert path[-1, 2] < -50.0  # through the crossing and on


def test_give_way_stops_at_the_start_until_ego_has_passed_then_goes():
    cars = [{"p": 30.0, "v": 12.0, "intention": GIVE_WAY}]
    sim = hand_sim(40.0, 10.0, cars, goal_distance=60.0)
    waiting = drive(sim, lambda t: STOP, 12.0)  # ego waits too: the car stops in front
    assert waiting[:, 2].min() > DELTA and waiting[-1, 3] < 0.3
    assert (waiting[:, 5] == 0).all()
    going = drive(sim, lambda t: KEEP, 10.0)  # ego goes: the car waits until it is through
    ego_clear = going[:, 1] < -P.collision_half
    first = int(np.argmax(ego_clear))
    assert going[:first, 2].min() > DELTA  # never into the intersection before ego is through
    assert going[first + 1, 4] > 0.0  # then it drives off
    assert going[-1, 5] == STGOutcome.SUCCESS and going[-1, 2] < DELTA


def test_cautious_slows_for_ego_but_does_not_stop():
    cars = [{"p": 30.0, "v": 12.0, "intention": CAUTIOUS}]
    path = drive(hand_sim(40.0, 10.0, cars), lambda t: STOP, 8.0)
    v = path[:, 3]
    assert v.min() < 0.7 * 12.0  # it slows for the crossing traffic
    assert v.min() >= P.cautious_ratio * 12.0 - 0.1  # but not below cautious_ratio * v_set
    assert path[-1, 2] < 0.0 and v[-1] > v.min()  # crosses, and speeds up again


def test_intentions_act_only_while_ego_has_not_passed():
    # ego already past the crossing: give way and cautious drive like take way
    for intention in (GIVE_WAY, CAUTIOUS):
        cars = [{"p": 30.0, "v": 12.0, "intention": intention}]
        path = drive(hand_sim(-4.0, 10.0, cars, goal_distance=60.0), lambda t: KEEP, 3.0)
        np.testing.assert_array_equal(path[:, 3], 12.0)


def test_a_car_keeps_its_distance_behind_the_car_ahead_on_its_road():
    cars = [{"p": 20.0, "v": 10.0}, {"p": 35.0, "v": 16.0}]  # the second one is faster
    sim = hand_sim(60.0, 10.0, cars, goal_distance=60.0)
    for _ in range(40):
        sim.step(np.array([STOP]))
        s = sim.state
        assert s.p[0, 1] - s.p[0, 0] > P.car_length  # no car drives into the one ahead
    assert s.p[0, 1] - s.p[0, 0] == pytest.approx(P.lane_distance, abs=0.5)
    assert s.v[0, 1] == pytest.approx(10.0, abs=0.3)


# --- observation -------------------------------------------------------------------------
def random_states(prm, n_envs=64, n_steps=12, seed=5):
    """A batch after some random decisions (its state copied), and that sim."""
    env = STGVecEnv(prm, n_envs, seed=seed, observation="raw")
    env.reset(seed=seed)
    g = np.random.default_rng(seed)
    for _ in range(n_steps):
        env.step(g.integers(0, prm.n_actions, n_envs))
    return env.sim


@pytest.mark.parametrize("changes", [{}, {"crossings": 2, "d_cross": 8.0}])
def test_predicted_accelerations_are_what_the_controller_applies_next(changes):
    prm = P.replace(substeps=1, **changes)  # one physics step per decision: "the next step"
    sim = random_states(prm)
    s0 = sim.state.copy()
    obs = sim.observe()[0]
    ego, _ = split_observation(obs, sim.layout)
    predicted = ego[:, 4:]  # a_next_1 .. a_next_6, raw m/s^2
    assert np.ptp(predicted, axis=1).max() > 1.0  # the actions do differ
    for k in range(prm.n_actions):
        sim.state = s0.copy()
        sim.step(np.full(sim.num_envs, k))
        np.testing.assert_array_equal(sim.state.ego_a.astype(np.float32), predicted[:, k])


def test_observation_layout_scales_and_absent_cars():
    env = STGVecEnv(P.replace(n_cars_min=2, n_cars_max=2), 8, seed=1)
    obs, info = env.reset()
    assert obs.shape == (8, 30) and env.layout.dim == 30
    assert env.layout.ego_names[:4] == ("p_ego", "v_ego", "a_ego", "delta_ego")
    assert env.layout.car_names == ("p_ego_cross", "p", "v", "a", "delta")
    ego, cars = split_observation(obs, env.layout)
    s = env.sim.state
    np.testing.assert_allclose(ego[:, 1], s.ego_v / P.v_max, rtol=1e-6)
    np.testing.assert_allclose(cars[:, :2, 1], s.p[:, :2] / P.sight_range, rtol=1e-6)
    np.testing.assert_allclose(cars[:, :2, 2], s.v[:, :2] / P.v_max, rtol=1e-6)
    np.testing.assert_allclose(cars[:, :, 4][:, :2], DELTA / P.sight_range, rtol=1e-6)
    assert (cars[:, 2:] == -1.0).all()  # absent cars: -1 in every feature
    assert np.abs(obs).max() <= 1.0
    np.testing.assert_array_equal(info["action_mask"][:, 2:], info["car_mask"])
    assert info["action_mask"][:, :2].all() and (info["intention"][:, 2:] == -1).all()


def test_a_car_out_of_sight_is_not_there():
    sim = hand_sim(40.0, 10.0, [{"p": 30.0, "v": 12.0}, {"p": -150.0, "v": 12.0}])
    obs, visible, mask, intention = sim.observe()
    assert visible[0].tolist() == [True, False, False, False]
    assert (obs[0, 15:20] == -1.0).all() and not mask[0, CAR2] and intention[0, 1] == -1


# --- invalid actions -----------------------------------------------------------------------
def same_state_two_actions(prm, a, b):
    sims = [hand_sim(40.0, 12.0, [{"p": 30.0, "v": 12.0}], **prm) for _ in (a, b)]
    res = [sim.step(np.array([act])) for sim, act in zip(sims, (a, b))]
    return sims, [float(r[1][0]) for r in res]


def test_paper_a_invalid_action_costs_minus_one_and_keeps_set_speed():
    (keep, wrong), (r_keep, r_wrong) = same_state_two_actions({}, KEEP, CAR2)  # car 2 absent
    assert r_wrong == pytest.approx(r_keep - 1.0)
    for name in ("ego_p", "ego_v", "ego_a", "p", "v"):
        np.testing.assert_array_equal(getattr(wrong.state, name), getattr(keep.state, name))
    assert wrong.state.invalid_actions[0] == 1 and keep.state.invalid_actions[0] == 0


def test_paper_b_masks_invalid_actions_and_does_not_punish_them():
    changes = {"invalid_action": "mask"}
    (keep, wrong), (r_keep, r_wrong) = same_state_two_actions(changes, KEEP, CAR2)
    assert r_wrong == r_keep  # run as keep set speed, no reward -1
    np.testing.assert_array_equal(wrong.state.ego_p, keep.state.ego_p)
    assert keep.observe()[2][0].tolist() == [True, True, True, False, False, False]
    env = STGVecEnv(P.replace(**changes), 4, seed=0)
    _, info = env.reset()
    _, _, _, _, info = env.step(np.zeros(4, dtype=np.int64))
    assert info["action_mask"].shape == (4, 6) and info["final_action_mask"].shape == (4, 6)


def test_invalid_actions_are_counted_per_episode():
    env = STGVecEnv(P.replace(n_cars_min=1, n_cars_max=1), 4, seed=0)
    env.reset()
    counted = []
    for _ in range(200):
        _, _, term, trunc, info = env.step(np.full(4, 5))  # car 4: never there
        counted += info["episode_values"]["invalid_actions"][term | trunc].tolist()
        steps = info["episode_steps"][term | trunc]
        assert (info["episode_values"]["invalid_actions"][term | trunc] == steps).all()
    assert counted and min(counted) >= 1


# --- outcomes and rewards ----------------------------------------------------------------
def test_success_reward_is_one_minus_the_time_share():
    sim = hand_sim(10.0, 20.0, [{"p": 50.0, "v": 10.0, "intention": GIVE_WAY}])
    path = drive(sim, lambda t: KEEP, 5.0)
    assert path[-1, 5] == STGOutcome.SUCCESS
    tau = sim.state.substep[0] * P.dt_physics
    assert path[-1, 6] == pytest.approx(1.0 - tau / P.time_limit)


def test_collision_costs_two():
    sim = hand_sim(20.0, 15.0, [{"p": 20.0, "v": 15.0, "intention": TAKE_WAY}])
    path = drive(sim, lambda t: KEEP, 5.0)
    assert path[-1, 5] == STGOutcome.COLLISION and path[-1, 6] == pytest.approx(-2.0)
    assert abs(sim.state.ego_p[0]) < P.collision_half  # frozen at the event, in the crossing


def test_timeout_costs_a_tenth_and_is_a_truncation():
    env = STGVecEnv(P.replace(time_limit=3.0), 16, seed=2)
    env.reset()
    for _ in range(15):  # 15 decisions of 0.2 s = tau_m
        _, rew, term, trunc, info = env.step(np.full(16, STOP))
    out = info["outcome"]
    assert (out == STGOutcome.TIMEOUT).any()
    np.testing.assert_array_equal(trunc, out == STGOutcome.TIMEOUT)
    assert not term[out == STGOutcome.TIMEOUT].any()
    np.testing.assert_allclose(rew[out == STGOutcome.TIMEOUT], -0.1)
    np.testing.assert_allclose(info["episode_time"][out == STGOutcome.TIMEOUT], 3.0)


def test_every_other_step_pays_for_jerk():
    sim = hand_sim(40.0, 12.0, [{"p": 30.0, "v": 12.0}])
    a0 = sim.state.ego_a[0]
    _, r = sim.step(np.array([STOP]))
    j = (sim.state.ego_a[0] - a0) / P.decision_period  # m/s^3 over the decision
    assert j != 0.0
    assert r[0] == pytest.approx(-((j / P.j_max) ** 2) * P.decision_period / P.time_limit)


def test_outcomes_all_occur_and_episodes_return_their_rewards():
    env = STGVecEnv(P, 32, seed=0)
    env.reset()
    g = np.random.default_rng(0)
    acc, seen = np.zeros(32), set()
    for _ in range(150):
        _, r, term, trunc, info = env.step(g.integers(0, 6, 32))
        acc += r
        done = term | trunc
        np.testing.assert_allclose(info["episode_return"][done], acc[done])
        seen |= set(info["outcome"][done].tolist())
        acc[done] = 0.0
    assert {STGOutcome.SUCCESS, STGOutcome.COLLISION} <= seen


# --- seeding -----------------------------------------------------------------------------
def play(num_envs, n_episodes, seed=3):
    """Episodes 0..n_episodes-1 under a policy of (episode, decision) only."""
    env = STGVecEnv(P, num_envs, seed=seed)
    obs, info = env.reset()
    first = {int(e): obs[i].copy() for i, e in enumerate(info["next_episode_index"])}
    steps = np.zeros(num_envs, dtype=np.int64)
    done_eps = {}
    while len([e for e in done_eps if e < n_episodes]) < n_episodes:
        ep = info["next_episode_index"]
        obs, _, term, trunc, info = env.step((ep * 7 + steps * 3) % 6)
        steps += 1
        for i in np.flatnonzero(term | trunc):
            done_eps[int(info["episode_index"][i])] = (
                int(info["outcome"][i]),
                float(info["episode_return"][i]),
                int(info["episode_steps"][i]),
            )
            steps[i] = 0
        for i, e in enumerate(info["next_episode_index"]):
            first.setdefault(int(e), obs[i].copy())
    return {e: done_eps[e] for e in range(n_episodes)}, first


def test_an_episode_is_a_function_of_seed_and_index_not_of_the_batch():
    one, first1 = play(1, 6)
    five, first5 = play(5, 6)
    many, first16 = play(16, 6)
    assert one == five == many
    for e in range(6):
        np.testing.assert_array_equal(first1[e], first16[e])
    single = STGEnv(P, seed=3)
    obs, _ = single.reset(seed=3, options={"episode_index": 4})
    np.testing.assert_array_equal(obs, first5[4])


# --- the double crossing (Paper B Fig. 5) -------------------------------------------------
def test_double_crossing_geometry_stop_line_and_goal():
    prm = {"crossings": 2, "d_cross": 25.0, "goal_distance": 10.0}
    cars = [{"p": 40.0, "v": 12.0, "lane": 0}, {"p": 45.0, "v": 12.0, "lane": 1}]
    sim = hand_sim(20.0, 10.0, cars, **prm)
    obs = sim.observe()[0][0]
    assert obs[10] == pytest.approx(20.0) and obs[15] == pytest.approx(45.0)  # p_ego_cross
    # past the first start, alpha_2 stops before the second crossing
    sim = hand_sim(2.0, 8.0, [], **prm)
    path = drive(sim, lambda t: STOP, 20.0)
    assert path[-1, 1] + 25.0 == pytest.approx(DELTA, abs=0.2) and path[-1, 5] == 0
    sim = hand_sim(2.0, 8.0, [], **prm)
    path = drive(sim, lambda t: KEEP, 20.0)
    assert path[-1, 5] == STGOutcome.SUCCESS and path[-1, 1] <= -35.0


def test_double_crossing_spawns_cars_on_both_roads():
    env = STGVecEnv(P.replace(crossings=2), 256, seed=0)
    env.reset()
    lane = env.sim.state.lane[env.sim.state.alive]
    assert 0.3 < lane.mean() < 0.7


def test_room_to_stop_puts_ego_at_least_its_braking_distance_before_the_line():
    env = STGVecEnv(P.replace(ego_room_to_stop=True), 512, seed=0)
    env.reset()
    s = env.sim.state
    braking = s.ego_v**2 / (2 * P.a_max)
    assert (s.ego_p >= braking + P.ego_p_min - 1e-9).all()
    assert (s.ego_p <= braking + P.ego_p_max + 1e-9).all()
    # without it, Paper B's ranges: ego cannot stop before the line in most episodes
    plain = STGVecEnv(P, 512, seed=0)
    plain.reset()
    start = (P.lane_width + P.car_length) / 2
    can_stop = plain.sim.state.ego_v**2 / (2 * P.a_max) <= plain.sim.state.ego_p - start
    assert 0.2 < can_stop.mean() < 0.45


# --- the scalar reference, parameters, kind, gymnasium -----------------------------------
@pytest.mark.parametrize(
    "changes", [{}, {"crossings": 2, "d_cross": 4.0, "phi": 0.0}, {"ego_room_to_stop": True}]
)
def test_the_vectorised_env_equals_the_per_env_reference(changes):
    prm = P.replace(**changes)
    vec, ref = STGVecEnv(prm, 16, seed=4), STGReferenceVecEnv(prm, 16, seed=4)
    np.testing.assert_array_equal(vec.reset()[0], ref.reset()[0])
    g = np.random.default_rng(1)
    for _ in range(120):
        a = g.integers(0, 6, 16)
        o1, r1, t1, u1, i1 = vec.step(a)
        o2, r2, t2, u2, i2 = ref.step(a)
        np.testing.assert_array_equal(i1["outcome"], i2["outcome"])
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"crossings": 3}, "crossings"),
        ({"d_cross": 2.0}, "d_cross"),
        ({"invalid_action": "ignore"}, "invalid_action"),
        ({"n_cars_max": 5}, "n_cars_max"),
        ({"intention_weights": [1.0, 1.0]}, "intention_weights"),
        ({"c1": 0.4}, "c1"),
        ({"a_max": -5.0}, "a_max"),
        ({"sight_range": 40.0}, "sight_range"),
        ({"goal_distance": 1.0}, "goal_distance"),
        ({"substeps": 0}, "substeps"),
        ({"crossings": "two"}, "crossings"),
        ({"car_p_min": 60.0}, "car_p_min"),
        ({"p_second_road": 1.5}, "p_second_road"),
        ({"tau_m": 25.0}, "tau_m"),
    ],
)
def test_bad_params_are_refused_naming_the_key(changes, key):
    with pytest.raises(ValueError, match=key):
        STGParams.from_dict(changes)


def test_bad_actions_are_refused():
    env = STGVecEnv(P, 2)
    env.reset()
    with pytest.raises(ValueError, match="actions must be in 0..5"):
        env.step(np.array([0, 6]))


def test_the_env_kind_and_the_dqn_family():
    from tram.contract.agents import agent_kinds

    kind = env_kinds()["stg"]
    params = kind.resolve({"crossings": 2, "d_cross": 30.0})
    assert params["d_cross"] == 30.0 and params["substeps"] == P.substeps
    assert kind.observation_form == "car_set" and kind.outcomes.success == ("success",)
    assert kind.outcomes.truncations == ("timeout",)
    layout = kind.layout(params, "observed")
    assert (layout.ego_dim, layout.n_cars, layout.car_features) == (10, 4, 5)
    env = kind.make_vec(params, 3, 0, "observed")
    assert env.reset()[0].shape == (3, layout.dim)
    assert agent_kinds()["dqn"].supports(kind)


def test_gymnasium_single_and_vector():
    env = gym.make(STG_ID)
    obs, info = env.reset(seed=0)
    assert obs.shape == (30,) and env.action_space.n == 6 and "action_mask" in info
    vec = gym.make_vec(STG_ID, num_envs=3, vectorization_mode="vector_entry_point")
    obs, info = vec.reset(seed=0)
    assert type(vec.unwrapped).__name__ == "STGVecEnv" and obs.shape == (3, 30)
