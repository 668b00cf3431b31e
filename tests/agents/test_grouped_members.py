"""A group of K networks with a member axis: member k is the single network built with seed k."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig, ReplayBuffer, build_network
from tram.agents.grouped import build_group, member, paper_c_config, stack

SEEDS = (3, 11, 0, 42, 7)
VARIANTS = {
    "paper D (flatten, fill)": DQNConfig(),
    "dueling, max pool, mask": DQNConfig(dueling=True, car_reduce="max", empty_cars="mask"),
    "paper C (conv 32 -> 16, dueling)": paper_c_config(),
}


def _obs(rng, lead, ego_dim=4, n_cars=4, feats=6):
    obs = rng.normal(size=lead + (ego_dim + n_cars * feats,)).astype(np.float32)
    cars = obs[..., ego_dim:].reshape(lead + (n_cars, feats))
    cars[rng.random(lead + (n_cars,)) < 0.3] = -1.0  # absent slots
    return torch.from_numpy(obs)


def _single(cfg, seed):
    torch.manual_seed(seed)  # what a single run with this seed does before building its network
    return build_network(cfg, 4, 6, 4, 3)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_member_k_equals_the_single_network_built_with_seed_k(name):
    cfg = VARIANTS[name]
    group = build_group(lambda: build_network(cfg, 4, 6, 4, 3), SEEDS)
    singles = [_single(cfg, s) for s in SEEDS]
    for k, single in enumerate(singles):
        got = member(group, k).state_dict()
        want = single.state_dict()
        assert got.keys() == want.keys()
        assert all(torch.equal(got[n], want[n]) for n in want)  # bit-identical initial weights
    assert not torch.equal(singles[0].head.advantage.weight, singles[1].head.advantage.weight)
    # forward: each member on its own rows; group output == single outputs (float32 roundoff)
    x = _obs(np.random.default_rng(0), (len(SEEDS), 37))
    with torch.no_grad():
        q = group(x)
        want_q = torch.stack([s(x[k]) for k, s in enumerate(singles)])
    assert q.shape == (len(SEEDS), 37, 3)
    torch.testing.assert_close(q, want_q, rtol=1e-5, atol=1e-6)


def test_members_do_not_see_each_others_rows():
    cfg = DQNConfig(dueling=True)
    group = build_group(lambda: build_network(cfg, 4, 6, 4, 2), SEEDS)
    x = _obs(np.random.default_rng(1), (len(SEEDS), 8))
    with torch.no_grad():
        before = group(x)
        x2 = x.clone()
        x2[2] += 5.0  # change member 2's observations only
        after = group(x2)
    changed = (before - after).abs().amax(dim=(1, 2))
    assert changed[2] > 0 and torch.all(changed[[0, 1, 3, 4]] == 0)


def test_a_group_takes_extra_leading_axes_and_the_global_rng_is_untouched():
    cfg = DQNConfig()
    torch.manual_seed(5)
    expected = torch.rand(3)
    torch.manual_seed(5)
    group = build_group(lambda: build_network(cfg, 4, 6, 4, 2), (1, 2))
    assert torch.equal(torch.rand(3), expected)
    x = _obs(np.random.default_rng(2), (2, 3, 5))  # (K, B, Z, D), e.g. particle sets
    with torch.no_grad():
        q = group(x)
        single = member(group, 1)(x[1])
    assert q.shape == (2, 3, 5, 2)
    torch.testing.assert_close(q[1], single, rtol=1e-5, atol=1e-6)


def test_stack_and_member_round_trip_and_copies_share_no_storage():
    nets = [_single(DQNConfig(), s) for s in (1, 2, 3)]
    group = stack(nets)
    assert group.joint.layers[0].weight.shape == (3, 16 + 4 * 32, 64)
    m = member(group, 2)
    with torch.no_grad():
        m.head.advantage.weight.add_(1.0)
    assert torch.equal(group.head.advantage.weight[2], nets[2].head.advantage.weight)
    with pytest.raises(ValueError, match="single networks"):
        stack([group])
    with pytest.raises(IndexError):
        member(group, 3)
    with pytest.raises(ValueError, match="outside Dense"):
        stack([torch.nn.Linear(2, 2)])


def test_replay_with_members_keeps_each_members_transitions_apart():
    K, C, D = 3, 5, 2
    buf = ReplayBuffer(C, D, n_actions=2, members=K)

    def rows(start, n):  # value = transition id + 100 * member
        ids = np.arange(start, start + n, dtype=np.float32)
        return ids[None, :, None] + 100 * np.arange(K)[:, None, None]

    for start in (0, 4):  # 8 transitions per member: the first 3 are overwritten
        obs = np.repeat(rows(start, 4), D, axis=-1)
        act = (obs[..., 0] % 2).astype(np.int64)
        buf.add_batch(obs, act, obs[..., 0], obs + 0.5, np.zeros((K, 4)))
    assert len(buf) == C and buf.obs.shape == (K, C, D)
    for k in range(K):
        assert sorted(buf.obs[k, :, 0] - 100 * k) == [3, 4, 5, 6, 7]
    batch = buf.sample(64, np.random.default_rng(0))
    assert batch.obs.shape == (K, 64, D) and batch.next_mask.shape == (K, 64, 2)
    member_of_row = np.floor(batch.obs[..., 0] / 100)
    assert (member_of_row == np.arange(K)[:, None]).all()  # member k samples only buffer k
    np.testing.assert_array_equal(batch.next_obs, batch.obs + 0.5)
    np.testing.assert_array_equal(batch.reward, batch.obs[..., 0])
