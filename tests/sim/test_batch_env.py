"""The shared wrappers of tram/sim/batch_env.py on a toy simulator whose episodes are known in
closed form: episode k lasts k % 3 + 1 decision steps, its observation is (episode index +
1000 seed, steps taken, last action), and it ends in the timeout if k % 4 == 3, else the goal."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import IntEnum

import numpy as np
import pytest
from gymnasium import spaces

from tram.sim.batch_env import BatchOfOneEnv, BatchVecEnv, params_from


class ToyOutcome(IntEnum):
    NONE = 0
    GOAL = 1
    TIMEOUT = 2

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True)
class ToyParams:
    dt_physics: float = 0.5
    bonus: float = 0.0

    def to_dict(self):
        return asdict(self)

    @classmethod
    def from_dict(cls, d):
        return cls(**d)


@dataclass
class ToyState:
    substep: np.ndarray
    steps: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray
    presses: np.ndarray  # an extra per-episode value: decisions with action 1
    last: np.ndarray


class ToySim:
    def __init__(self, params, num_envs, seed, observation, backend):
        self.params, self.num_envs, self.seed, self.layout, self.backend = (
            params,
            num_envs,
            seed,
            None,
            backend,
        )
        z = lambda: np.zeros(num_envs, dtype=np.int64)
        self.state = ToyState(z(), z(), z(), np.zeros(num_envs), z(), z())

    def reset_slots(self, env, episodes):
        s = self.state
        s.ep_index[env] = episodes
        s.substep[env] = s.steps[env] = s.presses[env] = s.last[env] = 0
        s.ep_return[env] = 0.0

    def step(self, actions):
        s, actions = self.state, np.asarray(actions)
        s.steps += 1
        s.substep += 2
        s.presses += actions == 1
        s.last[:] = actions
        reward = np.ones(self.num_envs) + self.params.bonus
        s.ep_return += reward
        end = s.steps >= s.ep_index % 3 + 1
        code = np.where(s.ep_index % 4 == 3, ToyOutcome.TIMEOUT, ToyOutcome.GOAL)
        return np.where(end, code, 0).astype(np.int8), reward.astype(np.float32)


class ToyVecEnv(BatchVecEnv):
    params_type = ToyParams
    sim_type = ToySim
    outcomes = ToyOutcome
    episode_values = ("presses",)
    final_keys = ("seen",)

    def single_spaces(self):
        return spaces.Box(-1e6, 1e6, (3,), np.float32), spaces.Discrete(2)

    def observe(self, idx=None):
        s = self.sim.state
        rows = np.arange(self.num_envs) if idx is None else idx
        obs = np.stack(
            [s.ep_index[rows] + 1000 * self.sim.seed, s.steps[rows], s.last[rows]], axis=1
        ).astype(np.float32)
        return obs, {"seen": s.steps[rows] * 10}


class ToyEnv(BatchOfOneEnv):
    vector_env = ToyVecEnv


def test_params_from_instance_dict_none_and_overrides():
    assert params_from(ToyParams, None, {}) == ToyParams()
    assert params_from(ToyParams, ToyParams(bonus=2.0), {"dt_physics": 1.0}) == ToyParams(1.0, 2.0)
    assert params_from(ToyParams, {"bonus": 3.0}, {}) == ToyParams(bonus=3.0)


def test_same_step_autoreset_episode_counter_and_finals():
    E = 3
    env = ToyVecEnv({"bonus": 1.0}, num_envs=E, seed=0, max_episode_steps=99)
    obs, info = env.reset()
    assert obs[:, 0].tolist() == [0, 1, 2] and info["new_episode"].all()
    assert info["final_obs"] is not obs and np.array_equal(info["final_obs"], obs)
    assert info["episode_values"]["presses"].tolist() == [0, 0, 0]
    # episodes 0, 1, 2 last 1, 2, 3 steps: step 1 ends slot 0 (episode 0), which starts episode 3
    obs, rew, term, trunc, info = env.step([1, 0, 1])
    assert info["outcome"].tolist() == [ToyOutcome.GOAL, 0, 0]
    assert info["episode_index"].tolist() == [0, 1, 2]
    assert info["next_episode_index"].tolist() == [3, 1, 2]
    assert obs[:, 0].tolist() == [3, 1, 2] and obs[0, 1] == 0  # slot 0 restarted
    assert info["final_obs"][0].tolist() == [0, 1, 1]  # episode 0 after its one step
    assert info["final_seen"].tolist() == [10, 10, 10] and info["seen"].tolist() == [0, 10, 10]
    assert info["episode_time"].tolist() == [1.0, 1.0, 1.0]
    assert info["episode_return"].tolist() == [2.0, 2.0, 2.0] and rew.dtype == np.float64
    assert info["presses"].tolist() == [1, 0, 1] and info["_final_obs"].tolist() == [1, 0, 0]
    assert term.tolist() == [True, False, False] and not trunc.any()
    # step 2 ends slot 1 (episode 1, 2 steps) and slot 0 (episode 3: 1 step, a timeout):
    # the next indices go to the finished slots in slot order
    obs, rew, term, trunc, info = env.step([0, 1, 0])
    assert info["outcome"].tolist() == [ToyOutcome.TIMEOUT, ToyOutcome.GOAL, 0]
    assert info["next_episode_index"].tolist() == [4, 5, 2]
    assert trunc.tolist() == [True, False, False] and term.tolist() == [False, True, False]
    assert info["episode_values"]["presses"].tolist() == [0, 1, 1]
    assert info["final_obs"][:2, :2].tolist() == [[3, 1], [1, 2]]


def test_reset_seed_and_episode_start():
    env = ToyVecEnv(num_envs=2, seed=0)
    env.reset()
    env.step([0, 0])  # episode 0 ends: counter at 3
    assert env.reset()[1]["episode_index"].tolist() == [3, 4]  # no seed: the counter goes on
    assert env.reset(seed=5)[0][:, 0].tolist() == [5000, 5001]  # a seed restarts it at 0
    assert env.reset(options={"episode_start": 7})[1]["episode_index"].tolist() == [7, 8]
    with pytest.raises(RuntimeError):
        ToyVecEnv(num_envs=1).step([0])


def test_single_env_runs_the_vector_envs_episodes():
    vec = ToyVecEnv(num_envs=1, seed=2)
    first, _ = vec.reset()
    env = ToyEnv(seed=2)
    assert env.observation_space == vec.single_observation_space
    for k in range(6):
        obs, info = env.reset(options={"episode_index": 4} if k == 5 else None)
        assert info["episode_index"] == (4 if k == 5 else k) and info["seen"] == 0
        if k == 0:
            assert np.array_equal(obs, first[0])
        steps = 0
        while True:
            a = steps % 2
            obs, r, term, trunc, info = env.step(a)
            steps += 1
            if k < 5:  # the vector env of one, stepped alike, ends the same episode alike
                _, v_r, v_term, v_trunc, v_info = vec.step([a])
                assert v_info["episode_index"][0] == info["episode_index"]
                assert np.array_equal(v_info["final_obs"][0], obs) and v_r[0] == r
                assert (v_term[0], v_trunc[0]) == (term, trunc)
            if term or trunc:
                break
        k_ep = info["episode_index"]
        assert steps == k_ep % 3 + 1 and info["episode_steps"] == steps
        assert info["outcome_label"] == ("timeout" if k_ep % 4 == 3 else "goal")
        assert trunc == (k_ep % 4 == 3) and info["presses"] == steps // 2
        assert info["seen"] == 10 * steps  # a scalar of row 0 as its Python value:
        assert isinstance(info["presses"], int) and isinstance(info["seen"], int)
        with pytest.raises(RuntimeError):
            env.step(0)
