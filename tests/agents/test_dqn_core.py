"""Unit tests of the DQN building blocks: config, targets, masking, replay, network, checkpoint."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from tram.agents.dqn import (
    CarSetNet,
    DepthMean,
    DQNAgent,
    DQNConfig,
    DQNLearner,
    InputScaler,
    LinearSchedule,
    ReplayBatch,
    ReplayBuffer,
    SharedCarEncoder,
    build_network,
    masked_argmax,
    td_targets,
)


class TableQ(nn.Module):
    """Q(s, .) = table[s] for an integer state id stored in obs[:, 0]; one dummy parameter."""

    def __init__(self, table):
        super().__init__()
        self.table = torch.as_tensor(table, dtype=torch.float32)
        self.dummy = nn.Parameter(torch.zeros(()))

    def forward(self, obs):
        return self.table[obs[:, 0].long()] + 0.0 * self.dummy


# --- config ---------------------------------------------------------------------------------


def test_config_defaults_follow_table_2():
    c = DQNConfig()
    assert (c.batch_size, c.learning_rate, c.gamma, c.replay_size, c.target_update) == (
        128,
        1e-4,
        0.95,
        20_000,
        1_000,
    )
    assert c.double and not c.dueling and not c.q_masking and c.dropout == 0.0


def test_config_from_dict_rejects_unknown_keys_naming_them():
    assert DQNConfig.from_dict({"gamma": 0.9, "ego_hidden": [8]}).ego_hidden == (8,)
    with pytest.raises(ValueError, match="gama") as err:
        DQNConfig.from_dict({"gama": 0.9})
    assert "gamma" in str(err.value) and "batch_size" in str(err.value)
    with pytest.raises(ValueError):
        DQNConfig(car_reduce="sum")


def test_linear_schedule():
    s = LinearSchedule(1.0, 0.1, 100)
    assert (
        s(0) == 1.0
        and s(50) == pytest.approx(0.55)
        and s(100) == pytest.approx(0.1)
        and s(10**6) == pytest.approx(0.1)
    )


# --- targets (eq. D.22 vs D.6) ------------------------------------------------------------------

ONLINE = [[1.0, 2.0], [4.0, 0.0], [0.0, 9.0]]  # online Q for next states 0, 1, 2
TARGET = [[5.0, 3.0], [7.0, 6.0], [2.0, 1.0]]  # target Q


def _targets(double, terminated=(0, 0, 0), mask=None):
    next_obs = torch.tensor([[0.0], [1.0], [2.0]])
    reward = torch.tensor([1.0, -1.0, 0.5])
    m = None if mask is None else torch.tensor(mask)
    return td_targets(
        TableQ(ONLINE),
        TableQ(TARGET),
        next_obs,
        reward,
        torch.tensor(terminated, dtype=torch.float32),
        gamma=0.5,
        double=double,
        next_mask=m,
    ).tolist()


def test_double_q_target_uses_online_argmax_and_target_value():
    # online argmax: s0 -> 1, s1 -> 0, s2 -> 1; target values 3, 7, 1
    assert _targets(True) == pytest.approx([1 + 0.5 * 3, -1 + 0.5 * 7, 0.5 + 0.5 * 1])


def test_plain_target_is_max_of_target_network():
    assert _targets(False) == pytest.approx([1 + 0.5 * 5, -1 + 0.5 * 7, 0.5 + 0.5 * 2])


def test_terminal_transitions_do_not_bootstrap():
    assert _targets(True, terminated=(1, 0, 1)) == pytest.approx([1.0, -1 + 0.5 * 7, 0.5])


def test_q_mask_applies_to_target_argmax():
    mask = [[True, False], [False, True], [True, True]]
    # s0: only a=0 -> target 5; s1: only a=1 -> target 6; s2 unchanged
    assert _targets(True, mask=mask) == pytest.approx([1 + 0.5 * 5, -1 + 0.5 * 6, 0.5 + 0.5 * 1])
    assert _targets(False, mask=mask) == pytest.approx([1 + 0.5 * 5, -1 + 0.5 * 6, 0.5 + 0.5 * 2])


def test_learner_update_matches_hand_computed_double_target():
    """One SGD step: the loss is (y - Q(s,a))^2 with y from the double target."""
    cfg = DQNConfig(gamma=0.5, learning_rate=1e-3, target_update=1000)
    torch.manual_seed(0)
    net = build_network(cfg, 2, 2, 2)
    learner = DQNLearner(cfg, net)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(8, 6)).astype(np.float32)
    nxt = rng.normal(size=(8, 6)).astype(np.float32)
    batch = ReplayBatch(
        obs,
        rng.integers(0, 2, 8),
        rng.normal(size=8).astype(np.float32),
        nxt,
        (rng.random(8) < 0.5).astype(np.float32),
    )
    with torch.no_grad():
        q_on_next = net(torch.from_numpy(nxt)).numpy()
        q_tg_next = learner.target(torch.from_numpy(nxt)).numpy()
        q = net(torch.from_numpy(obs)).numpy()[np.arange(8), batch.action]
    y = batch.reward + 0.5 * (1 - batch.terminated) * q_tg_next[np.arange(8), q_on_next.argmax(1)]
    loss = learner.update(batch)
    assert loss == pytest.approx(float(np.mean((y - q) ** 2)), rel=1e-5)


def test_target_network_hard_update_every_n_grad_steps():
    cfg = DQNConfig(target_update=3, learning_rate=1e-2)
    learner = DQNLearner(cfg, build_network(cfg, 2, 2, 2))
    init = [p.clone() for p in learner.target.parameters()]
    rng = np.random.default_rng(1)
    buf = ReplayBuffer(64, 6)
    buf.add_batch(
        rng.normal(size=(64, 6)).astype(np.float32),
        rng.integers(0, 2, 64),
        rng.normal(size=64),
        rng.normal(size=(64, 6)).astype(np.float32),
        np.zeros(64),
    )

    def same(a, b):
        return all(torch.equal(x, y) for x, y in zip(a, b))

    for _ in range(2):
        learner.update(buf.sample(16, rng))
    assert same(learner.target.parameters(), init)  # untouched before N_update
    assert not same(learner.online.parameters(), init)
    learner.update(buf.sample(16, rng))
    assert same(learner.target.parameters(), learner.online.parameters())  # copied at step 3
    learner.update(buf.sample(16, rng))
    assert not same(learner.target.parameters(), learner.online.parameters())
    assert not any(p.requires_grad for p in learner.target.parameters())


@pytest.mark.parametrize("huber", [False, True])
def test_learner_fits_a_fixed_regression(huber):
    """Terminal-only batch: the loss must drop as Q(s, a) fits r."""
    cfg = DQNConfig(learning_rate=3e-3, huber=huber, huber_delta=1.0)
    torch.manual_seed(0)
    learner = DQNLearner(cfg, build_network(cfg, 2, 2, 2))
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 6)).astype(np.float32)
    act = rng.integers(0, 2, 64)
    batch = ReplayBatch(
        obs, act, (obs[:, 0] * (2 * act - 1)).astype(np.float32), obs, np.ones(64, np.float32)
    )
    first = learner.update(batch)
    for _ in range(300):
        last = learner.update(batch)
    assert last < 0.2 * first


# --- Q-masking in acting ----------------------------------------------------------------------


def test_q_masking_never_picks_masked_action():
    cfg = DQNConfig(q_masking=True)
    torch.manual_seed(0)
    net = build_network(cfg, 2, 2, 2, n_actions=3)
    learner = DQNLearner(cfg, net)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(500, 6)).astype(np.float32)
    mask = np.ones((500, 3), bool)
    mask[np.arange(500), rng.integers(0, 3, 500)] = False
    mask[::7] = [False, False, True]  # some rows have a single available action
    for eps in (0.0, 0.5, 1.0):
        a = learner.act(obs, eps, rng, mask)
        assert mask[np.arange(500), a].all()
    agent = DQNAgent(net, cfg, epsilon=0.3)
    a = agent.act(obs, {"action_mask": mask})
    assert a.dtype == np.int64 and a.shape == (500,) and mask[np.arange(500), a].all()
    # without masking the unmasked greedy choice does hit masked actions
    greedy = learner.q_values(obs).argmax(1)
    assert not mask[np.arange(500), greedy].all()
    q = torch.tensor([[3.0, 1.0], [0.0, 2.0]])
    assert masked_argmax(q, torch.tensor([[False, True], [True, False]])).tolist() == [1, 0]


# --- replay -----------------------------------------------------------------------------------


def _rows(start, n, dim=3):
    return np.arange(start, start + n, dtype=np.float32)[:, None].repeat(dim, 1)


def test_replay_wraps_and_overwrites_oldest():
    buf = ReplayBuffer(5, 3, n_actions=2)
    buf.add_batch(_rows(0, 3), np.arange(3), np.arange(3), _rows(100, 3), np.array([0, 1, 0]))
    assert len(buf) == 3 and buf.pos == 3
    buf.add_batch(
        _rows(3, 4),
        np.arange(3, 7),
        np.arange(3, 7),
        _rows(103, 4),
        np.zeros(4),
        next_mask=np.array([[True, False]] * 4),
    )
    assert len(buf) == 5 and buf.pos == 2 and buf.added == 7
    # slots 0, 1 overwritten by transitions 5, 6; slots 2..4 hold 2, 3, 4
    assert buf.action.tolist() == [5, 6, 2, 3, 4]
    assert buf.obs[:, 0].tolist() == [5, 6, 2, 3, 4]
    assert buf.next_obs[:, 0].tolist() == [105, 106, 102, 103, 104]
    assert buf.next_mask[2].tolist() == [True, True] and buf.next_mask[3].tolist() == [True, False]
    # a batch larger than the capacity keeps only the newest transitions
    buf.add_batch(_rows(10, 12), np.arange(10, 22), np.zeros(12), _rows(0, 12), np.zeros(12))
    assert sorted(buf.action.tolist()) == [17, 18, 19, 20, 21]


def test_replay_samples_only_stored_rows_consistently():
    buf = ReplayBuffer(100, 3)
    buf.add_batch(
        _rows(0, 10), np.arange(10), np.arange(10) * 2.0, _rows(50, 10), np.arange(10) % 2
    )
    b = buf.sample(4000, np.random.default_rng(0))
    assert b.obs.shape == (4000, 3) and b.next_mask is None
    i = b.action
    assert set(i.tolist()) == set(range(10))  # never an empty slot
    np.testing.assert_array_equal(b.obs[:, 0], i)
    np.testing.assert_array_equal(b.reward, 2.0 * i)
    np.testing.assert_array_equal(b.next_obs[:, 0], 50 + i)
    np.testing.assert_array_equal(b.terminated, i % 2)
    counts = np.bincount(i, minlength=10)
    assert counts.min() > 300  # uniform
    again = buf.sample(4000, np.random.default_rng(0))
    np.testing.assert_array_equal(again.action, b.action)  # deterministic given the generator
    with pytest.raises(ValueError):
        ReplayBuffer(4, 3).sample(1, np.random.default_rng(0))


# --- network ----------------------------------------------------------------------------------


def test_shared_car_encoder_is_permutation_equivariant():
    torch.manual_seed(0)
    enc = SharedCarEncoder(4, (32, 16))
    cars = torch.randn(8, 5, 4)
    perm = torch.tensor([3, 0, 4, 1, 2])
    torch.testing.assert_close(enc(cars[:, perm]), enc(cars)[:, perm])
    # one weight set for all slots: each slot's encoding depends only on its own features
    single = torch.stack([enc(cars[:, n]) for n in range(5)], dim=1)
    torch.testing.assert_close(enc(cars), single)


@pytest.mark.parametrize("reduce", ["max", "mean"])
@pytest.mark.parametrize("empty", ["fill", "mask"])
def test_pooled_network_is_permutation_invariant(reduce, empty):
    torch.manual_seed(0)
    net = CarSetNet(4, 2, 4, car_reduce=reduce, empty_cars=empty, dueling=True)
    obs = torch.randn(16, 4 + 8)
    obs[:3, 10:] = -1.0  # an absent slot
    perm = [2, 0, 3, 1]
    ego, cars = net.split(obs)
    torch.testing.assert_close(net.forward_split(ego, cars[:, perm]), net(obs))


def test_flatten_network_distinguishes_slots_and_masking_ignores_absent_cars():
    torch.manual_seed(0)
    obs = torch.randn(16, 12)
    obs[:, 10:] = -1.0  # slot 3 absent
    flat = CarSetNet(4, 2, 4)
    ego, cars = flat.split(obs)
    assert not torch.allclose(flat.forward_split(ego, cars[:, [1, 0, 2, 3]]), flat(obs))
    masked = CarSetNet(4, 2, 4, empty_cars="mask")
    appear = obs.clone()
    appear[:, 10] = 5.0  # slot 3 now holds a car: the output must change
    assert not torch.allclose(masked(appear), masked(obs))
    for reduce in ("flatten", "max", "mean"):
        m = CarSetNet(4, 2, 4, car_reduce=reduce, empty_cars="mask")
        h_cars = m.car(cars)
        present = (cars != -1).any(-1)
        pooled = m.pool(h_cars, present)
        pooled_changed = m.pool(h_cars + 7.0 * (~present).unsqueeze(-1), present)
        torch.testing.assert_close(pooled, pooled_changed)  # encodings of absent slots are ignored


def test_depth_axis_and_depth_mean():
    """(B, Z, D) observations give (B, Z, A); DepthMean reduces Z as QPF's depth-reducing layer."""
    torch.manual_seed(0)
    net = CarSetNet(4, 4, 4, dueling=True)
    obs = torch.randn(3, 7, 20)
    q = net(obs)
    assert q.shape == (3, 7, 2)
    torch.testing.assert_close(q[:, 4], net(obs[:, 4]))
    torch.testing.assert_close(DepthMean()(q), q.mean(1))


def test_dueling_head_has_mean_zero_advantage():
    torch.manual_seed(0)
    net = CarSetNet(4, 2, 4, dueling=True)
    h = torch.randn(5, net.head.advantage.weight.shape[0])
    q = net.head(h)
    torch.testing.assert_close(q.mean(-1, keepdim=True), net.head.value(h))


# --- agent / checkpoint -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "options", [{}, {"dueling": True, "dropout": 0.2, "car_reduce": "max", "empty_cars": "mask"}]
)
def test_checkpoint_round_trip_gives_identical_q_values(tmp_path, options):
    cfg = DQNConfig(**options)
    torch.manual_seed(3)
    net = build_network(cfg, 4, 4, 4)
    scaler = InputScaler((90.0, 80.0, 5.0, 10.0), (50.0, 7.0, 1.0, 1.0), 4)
    agent = DQNAgent(net, cfg, observation="oracle", scaler=scaler)
    obs = np.random.default_rng(0).normal(size=(64, 20)).astype(np.float32) * 20
    obs[:5, 16:] = -1.0
    net.train()  # the agent acts greedily (no dropout) whatever mode the shared network is in
    q = agent.q_values(obs)
    np.testing.assert_array_equal(q, agent.q_values(obs))
    assert net.training
    agent.save(tmp_path / "dqn.pt")
    loaded = DQNAgent.load(tmp_path / "dqn.pt")
    assert loaded.observation == "oracle" and loaded.config == cfg and loaded.scaler == scaler
    np.testing.assert_array_equal(loaded.q_values(obs), q)
    np.testing.assert_array_equal(loaded.act(obs, {}), q.argmax(1))
    loaded.reset(np.ones(64, bool), obs, {})


def test_agent_protocol():
    from tram.contract.agent import Agent

    cfg = DQNConfig()
    agent = DQNAgent(build_network(cfg, 4, 2, 4), cfg)
    assert isinstance(agent, Agent) and agent.observation == "observed"
    # Any env kind's variant name is accepted (the env kind validates it at load); an empty
    # or non-string one is not.
    assert DQNAgent(build_network(cfg, 4, 2, 4), cfg, observation="true").observation == "true"
    for bad in ("", None):
        with pytest.raises(ValueError):
            DQNAgent(build_network(cfg, 4, 2, 4), cfg, observation=bad)


def test_the_fig2_networks_functional_dropout_is_off_when_acting():
    """The MLP drops out with F.dropout, not an nn.Dropout module: the learner must still act
    (and take the double-DQN argmax) in eval mode, deterministically."""
    net = CarSetNet(4, 2, 4, dropout=0.5)
    learner = DQNLearner(DQNConfig(), net)
    assert learner._stochastic
    obs = np.random.default_rng(0).standard_normal((8, 4 + 2 * 4)).astype(np.float32)
    assert np.array_equal(learner.q_values(obs), learner.q_values(obs))
    assert learner.online.training  # and back to training mode for the updates
    assert not DQNLearner(DQNConfig(), CarSetNet(4, 2, 4))._stochastic
