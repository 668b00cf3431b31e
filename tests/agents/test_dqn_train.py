"""Training-loop tests: a toy vector env that is trivially learnable, truncation handling,
determinism, and (when tram.sim exists) a short run on the real intersection environment."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
import torch

import tram.agents.dqn.train as train_mod
from tram.agents.dqn import DQNAgent, DQNConfig
from tram.agents.dqn.train import train
from tram.contract.envs import EnvKind, OutcomeSpec
from tram.sim.paper_d.kind import OUTCOMES as PAPER_D_OUTCOMES

GOAL, COLLISION, TIMEOUT = 1, 2, 5


@dataclass(frozen=True)
class ToyLayout:
    ego_dim: int = 4
    n_cars: int = 2
    car_features: int = 2
    ego_names: tuple = ("k", "e1", "e2", "e3")
    car_names: tuple = ("c", "w")

    @property
    def dim(self) -> int:
        return self.ego_dim + self.n_cars * self.car_features


class ToyCrossing(gym.vector.VectorEnv):
    """Each step one car shows c ~ U(-1, 1) in slot 0 (slot 1 is absent, -1). Take way (0) with
    c > 0 reaches the goal (+1), with c <= 0 collides (-1); yield (1) costs -0.05 and draws a
    new c; after 3 yields the episode times out (truncation). Optimal: go iff c > 0, giving
    goal 87.5 %, collision 0 %, timeout 12.5 %. Same-step autoreset like IntersectionVecEnv."""

    MAX_STEPS = 3

    def __init__(self, num_envs: int, seed: int, observation: str = "observed"):
        self.num_envs = num_envs
        self.layout = ToyLayout()
        self.single_action_space = gym.spaces.Discrete(2)
        self.single_observation_space = gym.spaces.Box(
            -np.inf, np.inf, (self.layout.dim,), np.float32
        )
        self.rng = np.random.default_rng(seed)
        self.k = np.zeros(num_envs, np.int64)
        self.c = np.zeros(num_envs)
        self.ret = np.zeros(num_envs)
        self.idx = np.arange(num_envs)
        self.next_idx = num_envs

    def _obs(self):
        obs = np.full((self.num_envs, self.layout.dim), -1.0, np.float32)
        obs[:, 0] = self.k / self.MAX_STEPS
        obs[:, 1:4] = 0.0
        obs[:, 4] = self.c
        obs[:, 5] = 0.5
        return obs

    def _info(self, obs, **extra):
        return {"oracle_obs": obs, "final_obs": obs.copy(), **extra}

    def reset(self, *, seed=None, options=None):
        self.c = self.rng.uniform(-1, 1, self.num_envs)
        obs = self._obs()
        return obs, self._info(
            obs, outcome=np.zeros(self.num_envs, np.int8), episode_index=self.idx.copy()
        )

    def step(self, actions):
        go = np.asarray(actions) == 0
        win = self.c > 0
        reward = np.where(go, np.where(win, 1.0, -1.0), -0.05)
        self.k += ~go
        terminated = go
        truncated = ~go & (self.k >= self.MAX_STEPS)
        outcome = np.where(
            go, np.where(win, GOAL, COLLISION), np.where(truncated, TIMEOUT, 0)
        ).astype(np.int8)
        self.ret += reward
        self.c = self.rng.uniform(-1, 1, self.num_envs)
        final = self._obs()
        info = {
            "outcome": outcome,
            "episode_index": self.idx.copy(),
            "episode_return": self.ret.copy(),
            "episode_steps": self.k + go,
            "episode_time": 2.0 * (self.k + go),
        }
        done = terminated | truncated
        n = int(done.sum())
        self.idx[done] = self.next_idx + np.arange(n)
        self.next_idx += n
        self.k[done] = 0
        self.ret[done] = 0.0
        self.c[done] = self.rng.uniform(-1, 1, n)
        obs = self._obs()
        info.update(oracle_obs=obs, final_obs=final)
        return obs, reward, terminated, truncated, info

    def close(self, **kwargs):
        pass


def toy_kind(outcomes: OutcomeSpec = PAPER_D_OUTCOMES) -> EnvKind:
    """The toy crossing as an env kind (Paper D's outcome codes by default; no scaler)."""
    return EnvKind(
        name="toy",
        description="toy crossing",
        resolve=dict,
        make_vec=lambda params, n, seed, obs: ToyCrossing(n, seed, obs),
        layout=lambda params, obs: ToyLayout(),
        outcomes=outcomes,
        observations={"observed": "c and a constant"},
        observation_form="car_set",
    )


TOY_KIND = toy_kind()


TOY = DQNConfig(
    learning_rate=1e-3,
    target_update=100,
    replay_size=5_000,
    num_envs=16,
    grad_steps_per_env_step=0.25,
    learning_starts=500,
    eps_decay_steps=3_000,
    eps_end=0.02,
    eval_every=4_000,
    eval_episodes=400,
    eval_batch=100,
    ego_hidden=(16,),
    car_hidden=(16,),
    joint_hidden=(32,),
)


def _metric(result, name, step=None):
    rows = [(s, v) for s, n, v in result.metrics if n == name]
    return rows[-1][1] if step is None else dict(rows)[step]


def test_learner_improves_on_a_trivially_learnable_env(tmp_path):
    res = train(
        TOY,
        TOY_KIND,
        {},
        seed=0,
        observation="observed",
        total_env_steps=8_000,
        checkpoint_path=tmp_path / "toy.pt",
    )
    assert res.env_steps == 8_000 and res.grad_steps == int(0.25 * (8_000 - 496))
    assert {
        "goal_rate",
        "collision_rate",
        "safe_stop_rate",
        "deadlock_rate",
        "timeout_rate",
        "mean_return",
        "success_time",
    } <= {n for _, n, _ in res.metrics}
    assert [s for s, n, _ in res.metrics if n == "goal_rate"] == [4_000, 8_000]
    # optimum: goal 0.875, collision 0; a random policy collides in ~40 % of episodes
    assert _metric(res, "collision_rate") < 0.08
    assert _metric(res, "goal_rate") > 0.75
    assert _metric(res, "mean_return") > 0.6
    assert set(res.timing) >= {"simulate", "act", "learn"}
    # the checkpoint is the trained greedy agent
    loaded = DQNAgent.load(res.checkpoint_path)
    obs = ToyCrossing(64, 5).reset()[0]
    np.testing.assert_array_equal(loaded.q_values(obs), res.agent.q_values(obs))
    assert (loaded.act(obs, {}) == (obs[:, 4] <= 0)).mean() > 0.9  # go iff c > 0


def test_training_is_deterministic_given_the_seed(tmp_path):
    cfg = DQNConfig.from_dict({**TOY.to_dict(), "eval_every": 1_000, "eval_episodes": 50})
    runs = [
        train(
            cfg,
            TOY_KIND,
            {},
            seed=s,
            observation="observed",
            total_env_steps=1_600,
            checkpoint_path=tmp_path / f"{i}.pt",
        )
        for i, s in enumerate((7, 7, 8))
    ]
    learned = lambda r: [m for m in r.metrics if m[1] != "wall_time_s"]  # noqa: E731  clocks differ
    assert learned(runs[0]) == learned(runs[1])
    assert any(m[1] == "wall_time_s" for m in runs[0].metrics)
    w = [torch.load(r.checkpoint_path, weights_only=True)["state_dict"] for r in runs]
    assert all(torch.equal(w[0][k], w[1][k]) for k in w[0])
    assert not all(torch.equal(w[0][k], w[2][k]) for k in w[0])


def test_truncation_bootstraps_and_next_obs_is_the_final_observation(tmp_path, monkeypatch):
    stored = []

    class Recording(train_mod.ReplayBuffer):
        def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None):
            # train() is a seed group of one: drop the member axis
            stored.append(
                (
                    action.reshape(-1).copy(),
                    np.asarray(terminated).reshape(-1).copy(),
                    next_obs.reshape(-1, next_obs.shape[-1]).copy(),
                )
            )
            super().add_batch(obs, action, reward, next_obs, terminated, next_mask)

    monkeypatch.setattr(train_mod, "ReplayBuffer", Recording)
    cfg = DQNConfig.from_dict(
        {
            **TOY.to_dict(),
            "eps_start": 1.0,
            "eps_end": 1.0,
            "learning_starts": 10**9,
            "eval_episodes": 10,
            "normalize": False,
        }
    )
    train(
        cfg,
        TOY_KIND,
        {},
        seed=3,
        observation="observed",
        total_env_steps=800,
        checkpoint_path=tmp_path / "t.pt",
    )
    actions = np.concatenate([a for a, _, _ in stored])
    term = np.concatenate([t for _, t, _ in stored]).astype(bool)
    nxt = np.concatenate([n for _, _, n in stored])
    np.testing.assert_array_equal(term, actions == 0)  # only take-way steps terminate
    timeouts = (actions == 1) & np.isclose(
        nxt[:, 0], 1.0
    )  # the 3rd yield: step counter k = 3 in o'
    assert timeouts.sum() > 20 and not term[timeouts].any()  # truncated: stored as non-terminal
    # o' of a truncated step is the final observation (k = 3), never the next episode's first (k = 0)


HAS_SIM = importlib.util.find_spec("tram.sim.paper_d.vector_env") is not None


@pytest.mark.skipif(not HAS_SIM, reason="tram.sim.paper_d.vector_env not available")
@pytest.mark.parametrize("observation", ["observed", "oracle"])
def test_short_run_on_the_intersection_env(tmp_path, observation):
    from tram.contract.envs import env_kinds
    from tram.sim.paper_d.params import IntersectionParams

    params = IntersectionParams(n_cars=1)
    cfg = DQNConfig(
        num_envs=32,
        learning_starts=256,
        grad_steps_per_env_step=0.1,
        eval_every=1_000,
        eval_episodes=40,
        eval_batch=40,
    )
    progress = []
    res = train(
        cfg,
        env_kinds()["paperD"],
        params.to_dict(),
        seed=0,
        observation=observation,
        total_env_steps=2_048,
        checkpoint_path=tmp_path / "d.pt",
        on_progress=lambda d, t: progress.append((d, t)),
    )
    assert progress[-1] == (2_048, 2_048) and res.episodes > 0 and res.grad_steps > 0
    rates = sum(
        _metric(res, f"{n}_rate") for n in ("goal", "collision", "safe_stop", "deadlock", "timeout")
    )
    assert rates == pytest.approx(1.0)
    agent = DQNAgent.load(res.checkpoint_path)
    assert agent.observation == observation
    assert agent.network.car_features == (2 if observation == "observed" else 4)
    assert agent.scaler.car_scale[0] == params.p_lim


def test_learning_curve_rates_are_named_by_the_env_kinds_outcome_spec(tmp_path):
    spec = OutcomeSpec(
        codes={1: "win", 2: "crash", 5: "late"}, success=("win",), terminal=("win", "crash")
    )
    cfg = DQNConfig.from_dict(
        {**TOY.to_dict(), "eval_every": 400, "eval_episodes": 60, "learning_starts": 10**9}
    )
    res = train(
        cfg,
        toy_kind(spec),
        {},
        seed=0,
        observation="observed",
        total_env_steps=400,
        checkpoint_path=tmp_path / "t.pt",
    )
    names = {n for _, n, _ in res.metrics}
    assert {"win_rate", "crash_rate", "late_rate", "success_time"} <= names
    assert not {"goal_rate", "safe_stop_rate"} & names  # no Paper D label in a toy's curves
    assert sum(_metric(res, f"{n}_rate") for n in ("win", "crash", "late")) == pytest.approx(1.0)
    # success time: the mean time of the spec's success outcomes only ("win", not "late")
    from tram.contract.rollout import EpisodeResults

    ep = EpisodeResults(
        index=np.arange(4),
        outcome=np.array([1, 5, 1, 2], np.int8),
        episode_return=np.zeros(4),
        steps=np.ones(4, np.int64),
        time=np.array([2.0, 6.0, 4.0, 8.0]),
    )
    m = train_mod.outcome_metrics(ep, spec)
    assert m["success_time"] == pytest.approx(3.0) and m["win_rate"] == 0.5
    assert m["late_rate"] == 0.25 and m["crash_rate"] == 0.25
