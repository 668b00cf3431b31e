"""The shared simulator layers as a contract for any env, not only a driving one (issue 16):
box (float vector) actions pass through BatchVecEnv / BatchOfOneEnv / ReferenceLoop as they
are, episode time counts decision steps where the params have no physics step, an env names
its own truncations, and the counter-RNG stream tags are reserved per plug-in (same values
as the hand-picked constants they replace)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import IntEnum

import numpy as np
import pytest
from gymnasium import spaces

from tram.contract import plugins
from tram.contract.envs import FlatLayout
from tram.errors import TramError
from tram.sim.batch_env import BatchOfOneEnv, BatchVecEnv
from tram.sim.reference_loop import ReferenceLoop, ScalarEnv


class PointOutcome(IntEnum):
    NONE = 0
    ARRIVED = 1  # terminal
    HORIZON = 2  # a truncation, named by the env (no TIMEOUT member)


@dataclass(frozen=True)
class PointParams:
    """A point in the plane pushed by a 2-vector per step; no dt_physics: time is in steps."""

    horizon: int = 4
    radius: float = 0.3
    n_cars: int = 0  # the reference loop's slots (none)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> PointParams:
        return cls(**values)


def start(episode) -> np.ndarray:
    e = np.asarray(episode, np.float64)
    return np.stack([1.0 + 0.25 * e, -0.5 + 0 * e], -1)


@dataclass
class PointState:
    pos: np.ndarray
    steps: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray  # no substep: the wrappers must not need one


class PointSim:
    def __init__(self, params, num_envs, seed, observation, backend):
        self.params, self.num_envs, self.seed, self.backend = params, num_envs, seed, "numpy"
        self.layout = FlatLayout(2, ("x", "y"))
        z = np.zeros(num_envs, np.int64)
        self.state = PointState(np.zeros((num_envs, 2)), z.copy(), z.copy(), np.zeros(num_envs))

    def reset_slots(self, env, episodes):
        s = self.state
        s.pos[env], s.steps[env], s.ep_index[env], s.ep_return[env] = (
            start(episodes),
            0,
            episodes,
            0,
        )
        s.ep_index[env] = episodes

    def step(self, actions):
        assert actions.dtype == np.float64 and actions.shape == (self.num_envs, 2)
        s, p = self.state, self.params
        s.pos = s.pos + actions
        s.steps += 1
        dist = np.linalg.norm(s.pos, axis=1)
        reward = -dist
        s.ep_return += reward
        outcome = np.where(
            dist < p.radius,
            PointOutcome.ARRIVED,
            np.where(s.steps >= p.horizon, PointOutcome.HORIZON, PointOutcome.NONE),
        )
        return outcome.astype(np.int8), reward


class PointVecEnv(BatchVecEnv):
    params_type = PointParams
    sim_type = PointSim
    outcomes = PointOutcome
    truncations = (PointOutcome.HORIZON,)

    def single_spaces(self):
        return (
            spaces.Box(-np.inf, np.inf, (2,), np.float32),
            spaces.Box(-1.0, 1.0, (2,), np.float64),
        )

    def observe(self, idx=None):
        pos = self.sim.state.pos if idx is None else self.sim.state.pos[idx]
        return pos.astype(np.float32), {}  # float32, as the reference loop packs it

    def check_actions(self, actions):
        return np.asarray(actions, np.float64).reshape(self.num_envs, 2)


class PointEnv(BatchOfOneEnv):
    vector_env = PointVecEnv


class PointScalar(ScalarEnv):
    car_type = dict

    def reset(self, episode):
        self.ep, self.key, self.steps, self.ret = episode, 0, 0, 0.0
        self.pos = start(episode)

    def step(self, action):
        assert np.asarray(action).shape == (2,)
        self.pos = self.pos + np.asarray(action, np.float64)
        self.steps += 1
        dist = float(np.linalg.norm(self.pos))
        self.ret += -dist
        if dist < self.prm.radius:
            return PointOutcome.ARRIVED, -dist
        return (PointOutcome.HORIZON if self.steps >= self.prm.horizon else 0), -dist

    def observe(self, mode):
        return (self.pos.copy(),)


class PointLoop(ReferenceLoop):
    env_type = PointScalar
    outcomes = PointOutcome
    truncations = (PointOutcome.HORIZON,)


# the first step of slot 0 (episode 0, at (1, -0.5)) arrives; the others walk off to the horizon
ACTIONS = np.array([[-0.875, 0.375], [0.125, 0.25], [0.1, -0.1]])


def test_box_actions_step_the_vector_env_as_floats_with_time_in_steps():
    env = PointVecEnv(num_envs=3)
    obs, info = env.reset()
    assert obs.tolist() == [[1.0, -0.5], [1.25, -0.5], [1.5, -0.5]]
    assert env.action_space.shape == (3, 2)
    obs, reward, term, trunc, info = env.step(ACTIONS)
    # slot 0 arrived and restarted as episode 3; the others moved by the float actions exactly
    assert term.tolist() == [True, False, False] and trunc.tolist() == [False] * 3
    assert info["final_obs"][0].tolist() == [0.125, -0.125]
    assert obs[1:].tolist() == [[1.375, -0.25], np.float32([1.6, -0.6]).tolist()]
    assert obs[0].tolist() == start(3).tolist() and info["next_episode_index"][0] == 3
    assert info["episode_time"].dtype == np.float64
    assert info["episode_time"].tolist() == [1.0, 1.0, 1.0]  # decision steps: no dt_physics
    for _ in range(3):
        obs, reward, term, trunc, info = env.step(np.zeros((3, 2)))
    # the horizon (4 steps) is the env's own truncation: truncated, not terminated
    assert trunc.tolist() == [False, True, True] and not term.any()
    assert info["outcome"].tolist() == [0, PointOutcome.HORIZON, PointOutcome.HORIZON]
    assert info["episode_time"].tolist() == [3.0, 4.0, 4.0]


def test_the_single_env_takes_a_float_vector_and_labels_the_truncation():
    env = PointEnv()
    obs, info = env.reset(seed=0)
    assert obs.tolist() == [1.0, -0.5] and info["episode_time"] == 0.0
    obs, reward, term, trunc, info = env.step(np.array([0.25, 0.125]))
    assert obs.tolist() == [1.25, -0.375]  # not rounded to ints
    assert env.sim.state.pos.tolist() == [[1.25, -0.375]]
    assert info["episode_time"] == 1.0 and isinstance(info["episode_time"], float)
    for _ in range(3):
        obs, reward, term, trunc, info = env.step([0.0, 0.0])
    assert (term, trunc) == (False, True)
    assert info["outcome_label"] == "horizon" and info["episode_time"] == 4.0
    env.reset(options={"episode_index": 0})
    *_, term, trunc, info = env.step(ACTIONS[0])
    assert (term, trunc, info["outcome_label"]) == (True, False, "arrived")


def test_the_reference_loop_agrees_on_box_actions_and_truncations():
    vec, ref = PointVecEnv(num_envs=3), PointLoop(PointParams(), 3, 0)
    vec.reset()
    ref.reset()
    g = np.random.default_rng(0)
    for t in range(8):
        a = ACTIONS if t == 0 else g.uniform(-0.3, 0.3, (3, 2))
        v_obs, v_rew, v_term, v_trunc, v_info = vec.step(a)
        r_obs, r_rew, r_term, r_trunc, r_info = ref.step(a)
        np.testing.assert_array_equal(v_obs, r_obs)
        np.testing.assert_array_equal(v_rew, r_rew)
        assert v_term.tolist() == r_term.tolist() and v_trunc.tolist() == r_trunc.tolist()
        np.testing.assert_array_equal(v_info["episode_time"], r_info["episode_time"])
        np.testing.assert_array_equal(v_info["episode_index"], r_info["episode_index"])
    assert r_info["episode_time"].dtype == np.float64


def test_an_enum_with_timeout_truncates_on_it_by_default():
    class Timed(IntEnum):
        NONE = 0
        GOAL = 1
        TIMEOUT = 5

    class Untimed(IntEnum):
        NONE = 0
        DONE = 1

    from tram.sim.batch_env import truncation_codes

    assert truncation_codes(Timed, None).tolist() == [5]
    assert truncation_codes(Untimed, None).tolist() == []
    assert truncation_codes(Timed, (Timed.GOAL,)).tolist() == [1]


# --- counter-RNG stream tags -----------------------------------------------------------------
#: the tags as tram/sim/rng.py spelled them by hand before issue 16: the draws of every test and
#: every stored run depend on these values
OLD_TAGS = {
    "T_INIT_P": 1,
    "T_V0": 2,
    "T_VDES": 3,
    "T_ALPHA_B": 4,
    "T_YIELD": 5,
    "T_DELAY": 6,
    "T_CONFLICT": 7,
    "T_NOISE": 8,
    "T_SWITCH": 9,
    "T_ACCEL": 10,
    "T_PF_FLIP": 16,
    "T_PF_ACCEL": 17,
    "T_PF_RESAMPLE": 18,
    "T_PF_INIT_PV": 19,
    "T_PF_INIT_VDES": 20,
    "T_PF_INIT_AB": 21,
    "T_PF_INIT_ORDER": 22,
    "T_C_SCENARIO": 32,
    "T_C_NCARS": 33,
    "T_C_EGO_P": 34,
    "T_C_CAR_P": 35,
    "T_C_LANE": 36,
    "T_C_VDES": 37,
    "T_C_STOP": 38,
}


def test_the_stream_tags_keep_their_old_values_from_the_plugins_blocks():
    from tram.belief import streams as pf
    from tram.sim import rng
    from tram.sim.paper_c import streams as c
    from tram.sim.paper_d import streams as d

    found = {
        name: getattr(module, name)
        for module in (d, pf, c)
        for name in dir(module)
        if name.startswith("T_")
    }
    assert found == OLD_TAGS
    assert not [n for n in dir(rng) if n.startswith("T_")]  # no tag is spelled in the shared module
    declared = plugins.plugins()
    for module, plugin, block in ((d, "paperD", 0), (pf, "paperD", 1), (c, "paperC", 2)):
        assert block in declared[plugin].rng_blocks
        tags = [v for n, v in vars(module).items() if n.startswith("T_")]
        assert all(
            block * plugins.RNG_BLOCK_SIZE <= t < (block + 1) * plugins.RNG_BLOCK_SIZE for t in tags
        )


def test_rng_tags_refuse_a_block_the_plugin_did_not_claim():
    assert plugins.rng_tags("paperC", 2, ("a", "b"), first=3) == {"a": 35, "b": 36}
    with pytest.raises(ValueError, match="plug-in 'paperC' does not claim counter-RNG block 0"):
        plugins.rng_tags("paperC", 0, ("a",))
    with pytest.raises(ValueError, match="does not claim"):
        plugins.rng_tags("no-such-plugin", 2, ("a",))
    with pytest.raises(ValueError, match="a block holds 16 tags; 17 asked for"):
        plugins.rng_tags("paperD", 0, tuple("abcdefghijklmnop"), first=1)


def test_two_plugins_claiming_one_block_are_refused_in_one_line():
    a = plugins.Plugin(name="a", rng_blocks=(3, 4))
    b = plugins.Plugin(name="b", rng_blocks=(4,))
    with pytest.raises(TramError) as err:
        plugins._check_rng_blocks([a, b])
    line = str(err.value)
    assert "\n" not in line
    assert "'a' and 'b' both claim counter-RNG block 4" in line and "Plugin.rng_blocks" in line
    with pytest.raises(TramError, match="claims counter-RNG block 16"):
        plugins._check_rng_blocks([plugins.Plugin(name="c", rng_blocks=(16,))])
    plugins._check_rng_blocks(
        [a, plugins.Plugin(name="a", rng_blocks=(3,)), plugins.Plugin(name="d")]
    )
