"""The DQN family as a contract for any env kind with discrete actions (issue 16): a flat
observation trains a plain MLP (FlatNet) and evaluates, the kinds it pairs with come from what
an env kind declares (actions, observation form), truncations come from the env kind's
OutcomeSpec, and the car-set checkpoints keep their format."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import IntEnum

import numpy as np
import pytest
import torch
from gymnasium import spaces

import tram.agents.dqn.train as train_mod
from tram.agents.dqn import DQNAgent, DQNConfig
from tram.agents.dqn.network import CarSetNet, FlatNet, build_network
from tram.agents.dqn.train import is_flat, train, train_group
from tram.contract.agents import agent_kinds
from tram.contract.envs import EnvKind, FlatLayout, OutcomeSpec, env_kinds
from tram.contract.rollout import evaluate
from tram.sim.batch_env import BatchVecEnv
from tram.sim.layout import ObservationLayout

N_STATES = 4


class CorridorOutcome(IntEnum):
    NONE = 0
    GOAL = 1
    HORIZON = 2


@dataclass(frozen=True)
class CorridorParams:
    horizon: int = 6  # decisions; no dt_physics: episode time is in steps

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> CorridorParams:
        return cls(**values)


@dataclass
class CorridorState:
    state: np.ndarray
    steps: np.ndarray
    ep_index: np.ndarray
    ep_return: np.ndarray


class CorridorSim:
    """States 0..3 in a row; action 1 steps right, 0 left; state 3 is the goal (+1). An episode
    starts in state episode % 3 and is cut at the horizon."""

    def __init__(self, params, num_envs, seed, observation, backend):
        self.params, self.num_envs, self.seed, self.backend = params, num_envs, seed, "numpy"
        self.layout = N_STATES  # a flat kind's layout may be just its dimension
        z = np.zeros(num_envs, np.int64)
        self.state = CorridorState(z.copy(), z.copy(), z.copy(), np.zeros(num_envs))

    def reset_slots(self, env, episodes):
        s = self.state
        s.state[env], s.steps[env], s.ep_index[env], s.ep_return[env] = episodes % 3, 0, episodes, 0

    def step(self, actions):
        s = self.state
        s.state = np.clip(s.state + np.where(actions == 1, 1, -1), 0, N_STATES - 1)
        s.steps += 1
        goal = s.state == N_STATES - 1
        reward = np.where(goal, 1.0, -0.05)
        s.ep_return += reward
        outcome = np.where(
            goal,
            CorridorOutcome.GOAL,
            np.where(s.steps >= self.params.horizon, CorridorOutcome.HORIZON, 0),
        )
        return outcome.astype(np.int8), reward


class CorridorVecEnv(BatchVecEnv):
    params_type = CorridorParams
    sim_type = CorridorSim
    outcomes = CorridorOutcome
    truncations = (CorridorOutcome.HORIZON,)
    seen: list | None = None  # info["outcome"] of every step, where a test records them

    def single_spaces(self):
        return spaces.Box(0.0, 1.0, (N_STATES,), np.float32), spaces.Discrete(2)

    def observe(self, idx=None):
        st = self.sim.state.state if idx is None else self.sim.state.state[idx]
        return np.eye(N_STATES, dtype=np.float32)[st], {}

    def check_actions(self, actions):
        return np.asarray(actions).astype(np.int64).reshape(self.num_envs)

    def step(self, actions):
        out = super().step(actions)
        if self.seen is not None and self.num_envs == CFG.num_envs:  # training envs only
            self.seen.append(out[-1]["outcome"].copy())
        return out


def corridor_kind(env_type: type = CorridorVecEnv) -> EnvKind:
    return EnvKind(
        name="corridor",
        description="a 4-state corridor, one-hot observation",
        resolve=lambda p: CorridorParams.from_dict(p).to_dict(),
        make_vec=lambda params, n, seed, obs: env_type(params, num_envs=n, seed=seed),
        layout=lambda params, obs: FlatLayout(N_STATES),
        outcomes=OutcomeSpec(
            codes={1: "goal", 2: "horizon"}, success=("goal",), terminal=("goal",)
        ),
        observations={"onehot": "the state, one-hot"},
        time_unit="steps",
    )


CORRIDOR = corridor_kind()
CFG = DQNConfig(
    num_envs=4,
    batch_size=16,
    replay_size=1_000,
    learning_rate=1e-2,
    target_update=50,
    learning_starts=64,
    eps_decay_steps=200,
    eval_every=200,
    eval_episodes=9,
    eval_batch=3,
    ego_hidden=(16,),
    joint_hidden=(16,),
)


def test_dqn_trains_a_flat_mlp_and_evaluates(tmp_path):
    res = train(
        CFG,
        CORRIDOR,
        {},
        seed=0,
        observation="onehot",
        total_env_steps=400,
        checkpoint_path=tmp_path / "flat.pt",
    )
    net = res.agent.network
    assert isinstance(net, FlatNet) and (net.obs_dim, net.n_actions) == (N_STATES, 2)
    assert res.env_steps == 400 and res.grad_steps > 300
    names = {n for _, n, _ in res.metrics}
    assert {"goal_rate", "horizon_rate", "success_time", "loss"} <= names
    # the checkpoint says it is flat; the loaded agent acts as the trained one
    ckpt = torch.load(tmp_path / "flat.pt", weights_only=True)
    assert ckpt["layout"] == {"form": "flat", "obs_dim": N_STATES, "n_actions": 2}
    agent = DQNAgent.load(tmp_path / "flat.pt")
    assert isinstance(agent.network, FlatNet)
    obs = np.eye(N_STATES, dtype=np.float32)
    np.testing.assert_array_equal(agent.q_values(obs), res.agent.q_values(obs))
    out = evaluate(agent, lambda n: CorridorVecEnv(num_envs=n, seed=1), 9, batch_size=3)
    assert out.index.tolist() == list(range(9))
    assert set(out.outcome.tolist()) <= {1, 2}
    np.testing.assert_array_equal(out.time, out.steps.astype(np.float64))  # time in steps
    # a corridor this short is learnt: always right reaches the goal from every start
    assert (out.outcome == CorridorOutcome.GOAL).all() and out.steps.max() <= 3


def test_a_seed_group_stacks_the_flat_network(tmp_path):
    out = train_group(
        CFG,
        CORRIDOR,
        {},
        seeds=[0, 1],
        observation="onehot",
        total_env_steps=80,
        checkpoint_paths=[tmp_path / "a.pt", tmp_path / "b.pt"],
    )
    assert [type(r.agent.network) for r in out] == [FlatNet, FlatNet]
    assert all(isinstance(DQNAgent.load(r.checkpoint_path).network, FlatNet) for r in out)


class SaysHorizonIsTerminal(CorridorVecEnv):
    truncations = ()  # the env's own flags call the horizon terminal; the kind's spec does not


def test_truncations_come_from_the_env_kinds_outcome_spec(tmp_path, monkeypatch):
    stored = []

    class Recording(train_mod.ReplayBuffer):
        def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None):
            stored.append(np.asarray(terminated).reshape(-1).copy())
            return super().add_batch(obs, action, reward, next_obs, terminated, next_mask)

    monkeypatch.setattr(train_mod, "ReplayBuffer", Recording)
    monkeypatch.setattr(SaysHorizonIsTerminal, "seen", [])
    cfg = DQNConfig.from_dict({**CFG.to_dict(), "learning_starts": 10**9, "eval_episodes": 3})
    train(
        cfg,
        corridor_kind(SaysHorizonIsTerminal),
        {},
        seed=2,
        observation="onehot",
        total_env_steps=200,
        checkpoint_path=tmp_path / "t.pt",
    )
    outcome = np.concatenate(SaysHorizonIsTerminal.seen)
    terminated = np.concatenate(stored)
    assert (outcome == CorridorOutcome.HORIZON).sum() > 5  # the test means something
    # stored terminal exactly where the spec's terminal outcome ("goal") ended an episode
    assert terminated.tolist() == (outcome == CorridorOutcome.GOAL).tolist()


def test_the_dqn_pairs_with_what_an_env_kind_declares():
    dqn = agent_kinds()["dqn"]
    assert dqn.env_kinds is None and dqn.actions == ("discrete",)
    assert dqn.supports(CORRIDOR)
    for name in ("paperC", "paperD"):
        kind = env_kinds()[name]
        assert kind.observation_form == "car_set" and dqn.supports(kind)
    box = EnvKind(**{**CORRIDOR.__dict__, "name": "lqr", "actions": "box"})
    assert not dqn.supports(box)


def test_a_car_set_without_cars_is_flat_too():
    car_set = EnvKind(**{**CORRIDOR.__dict__, "observation_form": "car_set"})
    assert is_flat(CORRIDOR, N_STATES) and is_flat(CORRIDOR, FlatLayout(N_STATES))
    assert is_flat(car_set, ObservationLayout(4, 0, 2, ("a", "b", "c", "d"), ("p", "v")))
    assert not is_flat(car_set, ObservationLayout(4, 2, 2, ("a", "b", "c", "d"), ("p", "v")))


def test_a_car_set_checkpoint_keeps_its_format(tmp_path):
    net = build_network(DQNConfig(), 4, 2, 3, 2)
    assert type(net) is CarSetNet
    DQNAgent(net, DQNConfig()).save(tmp_path / "c.pt")
    ckpt = torch.load(tmp_path / "c.pt", weights_only=True)
    assert ckpt["format"] == "tram.dqn/1"
    assert ckpt["layout"] == {"ego_dim": 4, "n_cars": 3, "car_features": 2, "n_actions": 2}
    loaded = DQNAgent.load(tmp_path / "c.pt")
    assert type(loaded.network) is CarSetNet
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 10)).astype(np.float32)
    np.testing.assert_array_equal(loaded.q_values(obs), DQNAgent(net, DQNConfig()).q_values(obs))


@pytest.mark.parametrize("dueling", [False, True])
def test_the_flat_network_takes_the_configs_widths(dueling):
    from tram.agents.dqn.network import build_flat_network

    cfg = DQNConfig(ego_hidden=(8,), joint_hidden=(6, 5), dueling=dueling)
    net = build_flat_network(cfg, 3, 4)
    assert [layer.weight.shape[1] for layer in net.body.layers] == [8, 6, 5]
    assert net(torch.zeros(7, 3)).shape == (7, 4)
    assert (net.head.value is not None) == dueling
