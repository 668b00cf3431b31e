"""Details of the DQN blocks by hand: pooling modes, the absent-slot rule, dropout, Dense
initialisation, one-transition batches, agent names and exploration, the learner's options
(fused Adam, one pass over [s; s'] or two, members with masks), config limits and the
training loop's clocks and resumed episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_dqn_train import TOY, TOY_KIND

import tram.agents.dqn.train as train_mod
from tram.agents.dqn import (
    CarPool,
    CarSetNet,
    Dense,
    DQNAgent,
    DQNConfig,
    DQNLearner,
    ReplayBuffer,
    build_network,
)
from tram.agents.dqn.snapshot import Snapshot
from tram.agents.grouped import build_group

H = torch.tensor([[[1.0, 2.0], [3.0, -4.0], [5.0, 6.0]]])  # (1, N=3, H=2)
PRESENT = torch.tensor([[True, False, True]])


def test_pooling_modes_by_hand():
    flat = CarPool("flatten", 3, 2)
    assert flat.out_dim == 6 and flat(H).tolist() == [[1.0, 2.0, 3.0, -4.0, 5.0, 6.0]]
    assert flat(H, PRESENT).tolist() == [[1.0, 2.0, 0.0, 0.0, 5.0, 6.0]]
    mean = CarPool("mean", 3, 2)
    assert mean.out_dim == 2 and mean(H).tolist() == [[3.0, pytest.approx(4.0 / 3.0)]]
    assert mean(H, PRESENT).tolist() == [[3.0, 4.0]]  # absent slot ignored
    assert mean(H, torch.zeros(1, 3, dtype=bool)).tolist() == [[0.0, 0.0]]
    mx = CarPool("max", 3, 2)
    assert mx(H).tolist() == [[5.0, 6.0]] and mx(
        H, torch.tensor([[True, True, False]])
    ).tolist() == [[3.0, 2.0]]
    assert mx(H, torch.zeros(1, 3, dtype=bool)).tolist() == [[0.0, 0.0]]
    with pytest.raises(ValueError, match="unknown car pooling 'sum'"):
        CarPool("sum", 3, 2)


def _net(**kw) -> CarSetNet:
    torch.manual_seed(0)
    return CarSetNet(2, 2, 2, 2, ego_hidden=(4,), car_hidden=(3,), joint_hidden=(5,), **kw)


def test_fill_feeds_absent_slots_through_the_encoder_and_mask_removes_them():
    ego = torch.tensor([[0.5, -0.5]])
    cars = torch.tensor([[[0.2, 0.4], [-1.0, -1.0]]])  # slot 1 absent
    fill, mask = _net(empty_cars="fill"), _net(empty_cars="mask")
    enc = lambda n, keep: torch.cat([n.ego(ego), (n.car(cars) * keep).flatten(-2)], -1)  # noqa: E731
    keep_all, drop_absent = torch.ones(1, 2, 1), torch.tensor([[[1.0], [0.0]]])
    torch.testing.assert_close(
        fill.forward_split(ego, cars), fill.head(fill.joint(enc(fill, keep_all)))
    )
    torch.testing.assert_close(
        mask.forward_split(ego, cars), mask.head(mask.joint(enc(mask, drop_absent)))
    )


def test_dropout_reaches_every_block_and_only_acts_in_training():
    net = _net(dropout=0.5)
    assert net.ego.body.dropout == net.car.body.dropout == net.joint.dropout == 0.5
    x = torch.randn(8, net.obs_dim)
    net.train()
    torch.manual_seed(1)
    a = net(x)
    b = net(x)
    assert not torch.equal(a, b)  # units dropped at random
    net.eval()
    torch.testing.assert_close(net(x), net(x))
    assert _net().ego.body.dropout == 0.0


def test_dense_initialisation_is_that_of_nn_linear():
    torch.manual_seed(0)
    d = Dense(64, 256)
    bound = 1.0 / math.sqrt(64)
    for p in (d.weight, d.bias):
        assert p.abs().max() <= bound and p.max() > 0.9 * bound and p.min() < -0.9 * bound


def test_a_batch_of_one_transition_is_stored():
    buf = ReplayBuffer(4, 2)
    slots = buf.add_batch(
        np.ones((1, 2), np.float32),
        np.array([1]),
        np.array([0.5], np.float32),
        np.zeros((1, 2), np.float32),
        np.array([1.0], np.float32),
    )
    assert len(buf) == 1 and slots.tolist() == [0] and buf.reward[0] == 0.5
    assert (
        buf.add_batch(
            np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 2)), np.zeros(0)
        ).size
        == 0
    )


def test_agent_names_and_exploration():
    net = build_network(DQNConfig(ego_hidden=(4,), car_hidden=(4,), joint_hidden=(4,)), 4, 2, 2)
    assert DQNAgent(net, DQNConfig()).name == "dqn"
    assert DQNAgent(net, DQNConfig(), observation="oracle").name == "oracle-dqn"
    assert DQNAgent(net, DQNConfig(), name="x").name == "x"
    obs = np.zeros((200, 8), np.float32)
    agent = DQNAgent(net, DQNConfig(q_masking=True), epsilon=1.0, seed=3)
    acts = agent.act(obs, {})
    assert set(acts.tolist()) == {0, 1}  # epsilon 1: random actions in every env
    only_yield = np.array([[False, True]] * 200)
    assert (agent.act(obs, {"action_mask": only_yield}) == 1).all()


def test_config_limits():
    assert DQNConfig(batch_size=1, replay_size=1, num_envs=1, train_every=1, target_update=1)
    for bad in ({"batch_size": 0}, {"replay_size": 0}, {"num_envs": 0}, {"train_every": 0}):
        with pytest.raises(ValueError, match="^batch_size, replay_size, num_envs and train_every"):
            DQNConfig(**bad)
    with pytest.raises(ValueError, match="^target_update must be >= 1$"):
        DQNConfig(target_update=0)
    with pytest.raises(ValueError, match=r"^dropout must be in \[0, 1\), got 1.0$"):
        DQNConfig(dropout=1.0)


def test_learner_uses_fused_adam_on_cpu_and_the_networks_pass_choice():
    net = build_network(DQNConfig(), 4, 2, 2)
    learner = DQNLearner(DQNConfig(), net)
    assert learner.optimizer.defaults["fused"] is True
    assert learner._concat is True
    net.concat_double_forward = False
    assert DQNLearner(DQNConfig(), net)._concat is False


def test_members_act_within_their_masks():
    cfg = DQNConfig(ego_hidden=(4,), car_hidden=(4,), joint_hidden=(4,), q_masking=True)
    group = build_group(lambda: build_network(cfg, 4, 2, 2), [0, 1])
    learner = DQNLearner(cfg, group)
    assert learner.members == 2
    obs = np.random.default_rng(0).normal(size=(2, 50, 8)).astype(np.float32)
    mask = np.zeros((2, 50, 2), bool)
    mask[0, :, 1] = True  # member 0 may only yield, member 1 only take way
    mask[1, :, 0] = True
    for eps in (0.0, 1.0):
        rngs = [np.random.default_rng(1), np.random.default_rng(2)]
        acts = learner.act(obs, eps, rngs, mask)
        assert (acts[0] == 1).all() and (acts[1] == 0).all()


def test_training_clocks_add_up_and_a_resumed_run_keeps_its_episode_count(tmp_path, monkeypatch):
    cfg = DQNConfig.from_dict(
        {
            **TOY.to_dict(),
            "eval_every": 400,
            "eval_episodes": 40,
            "eval_batch": 40,
            "learning_starts": 128,
        }
    )
    res = train_mod.train(
        cfg,
        TOY_KIND,
        {},
        seed=1,
        observation="observed",
        total_env_steps=480,
        checkpoint_path=tmp_path / "a.pt",
    )
    assert all(v >= 0 for v in res.timing.values())
    assert sum(res.timing.values()) <= res.wall_time_s + 1e-6
    # resume: the environments restart at the next unused episode indices
    starts = []
    real = TOY_KIND.make_vec

    def make_vec(params, n, seed, obs):
        env = real(params, n, seed, obs)
        reset = env.reset
        env.reset = lambda **kw: (starts.append(kw.get("options")), reset(**kw))[1]
        return env

    kind = TOY_KIND.__class__(**{**TOY_KIND.__dict__, "make_vec": make_vec})
    snap = Snapshot(tmp_path / "s.pt", every=160)

    class Stop(Exception):
        pass

    def stop(step, _total):
        if snap.path.exists():
            raise Stop

    with pytest.raises(Stop):
        train_mod.train(
            cfg,
            kind,
            {},
            seed=1,
            observation="observed",
            total_env_steps=480,
            checkpoint_path=tmp_path / "b.pt",
            snapshot=snap,
            on_progress=stop,
        )
    episodes = torch.load(snap.path, weights_only=False)["episodes"]
    starts.clear()
    resumed = train_mod.train(
        cfg,
        kind,
        {},
        seed=1,
        observation="observed",
        total_env_steps=480,
        checkpoint_path=tmp_path / "b.pt",
        snapshot=snap,
    )
    assert resumed.resumed_from == 160
    assert {"episode_start": cfg.num_envs + int(episodes[0])} in starts
    assert resumed.wall_time_s < 600  # the saved wall time is the elapsed one, not a clock reading


def test_epsilon_greedy_explores_only_on_draws_below_epsilon():
    """u < epsilon with u ~ U[0, 1) explores with probability epsilon exactly: a draw equal to
    epsilon acts greedily."""
    from tram.agents.dqn.learner import epsilon_greedy

    class Draws:  # the exploration draws, then the scores of the random actions
        def __init__(self, u):
            self.calls = [np.asarray(u, float), np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])]

        def random(self, size):
            out = self.calls.pop(0)
            assert out.shape == (size if isinstance(size, tuple) else (size,))
            return out

    q = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])  # greedy: 0; random scores pick 1
    np.testing.assert_array_equal(epsilon_greedy(q, 0.5, Draws([0.5, 0.2, 0.7])), [0, 1, 0])
    np.testing.assert_array_equal(epsilon_greedy(q, 0.5, Draws([0.49, 0.5, 0.5])), [1, 0, 0])


def test_a_default_car_set_net_fills_empty_slots_and_takes_the_manual_backward():
    from tram.agents.dqn.network import CarSetNet

    net = CarSetNet(4, 2, 2)
    assert net.empty_cars == "fill" and net.manual_backward
    assert not CarSetNet(4, 2, 2, empty_cars="mask").manual_backward


def test_flat_adam_refuses_a_state_with_moments_for_only_some_parameters():
    from tram.agents.dqn.flat_adam import FlatAdam

    a, b = torch.nn.Parameter(torch.ones(2)), torch.nn.Parameter(torch.ones(3))
    ref = torch.optim.Adam([a, b], lr=0.1)
    a.grad = torch.ones(2)
    ref.step()  # b has no gradient: torch keeps moments for a only
    opt = FlatAdam([torch.nn.Parameter(torch.ones(2)), torch.nn.Parameter(torch.ones(3))], lr=0.1)
    with pytest.raises(ValueError) as err:
        opt.load_state_dict(ref.state_dict())
    assert str(err.value) == "FlatAdam: the state holds moments for only some parameters"


def test_an_agents_default_seed_is_zero_and_act_threads_are_set_and_restored():
    from tram.agents.dqn.agent import _threads

    net = build_network(DQNConfig(ego_hidden=(4,), car_hidden=(4,), joint_hidden=(4,)), 4, 2, 2)
    obs = np.zeros((64, 8), np.float32)
    default = DQNAgent(net, DQNConfig(), epsilon=0.5).act(obs, {})
    np.testing.assert_array_equal(
        default, DQNAgent(net, DQNConfig(), epsilon=0.5, seed=0).act(obs, {})
    )
    old = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with _threads(1):
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(old)


def test_an_empty_batch_returns_integer_slots():
    buf = ReplayBuffer(4, 2)
    idx = buf.add_batch(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    assert idx.dtype == np.int64 and buf.action[idx].size == 0  # usable as an index
