"""Ensemble RPF (Paper C, eqs. C.4-C.5, Algorithm 2): bootstrap masks and the fixed prior."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, build_network
from tram.agents.grouped import (
    BootstrapReplay,
    RPFConfig,
    build_ensemble,
    draw_acting_members,
    ensemble_q,
    member,
    paper_c_config,
    thompson_actions,
)

D = 4 + 4 * 6  # Paper C: ego features + 4 car slots of 6 features


def _add(buf, start, n, rng, admit=None, dim=D):
    ids = np.arange(start, start + n, dtype=np.float32)
    obs = np.repeat(ids[:, None], dim, 1)
    buf.add_batch(obs, np.zeros(n, np.int64), ids, obs, np.ones(n, np.float32), rng, admit=admit)


# --- bootstrap masks ---------------------------------------------------------------------------


def test_masks_admit_each_experience_with_p_add_independently_per_member():
    K, N, p = 10, 20_000, 0.5
    buf = BootstrapReplay(N, D, K, p)
    rng = np.random.default_rng(0)
    for start in range(0, N, 500):
        _add(buf, start, 500, rng)
    m = buf.admitted.astype(float)  # (N, K)
    sd = np.sqrt(p * (1 - p) / N)
    assert np.all(np.abs(m.mean(0) - p) < 5 * sd)  # every member's rate is p_add
    both = (m.T @ m) / N  # pairwise joint admission rates
    off = both[~np.eye(K, dtype=bool)]
    assert np.all(np.abs(off - p * p) < 5 * np.sqrt(p * p * (1 - p * p) / N))  # independent
    assert len({tuple(col) for col in buf.admitted.T[:, :64]}) == K  # members differ
    np.testing.assert_array_equal(buf.count, buf.admitted.sum(0))
    buf2 = BootstrapReplay(1000, D, 3, 0.2)
    _add(buf2, 0, 1000, np.random.default_rng(1))
    assert abs(buf2.admitted.mean() - 0.2) < 0.04


def test_member_rings_hold_exactly_their_admitted_live_experiences_through_wraps():
    C, K = 50, 4
    buf = BootstrapReplay(C, D, K, 0.5)
    rng = np.random.default_rng(3)
    for start in range(0, 500, 7):  # batches of 7 into 50 slots: many wrap-arounds
        _add(buf, start, 7, rng)
        for k in range(K):
            slots = buf.member_slots(k)
            live = np.flatnonzero(buf.admitted[: len(buf), k])
            assert sorted(slots.tolist()) == live.tolist()
            ids = buf.store.obs[slots, 0]
            assert np.all(np.diff(ids) > 0)  # oldest first
            assert ids.min() >= start + 7 - C  # nothing evicted survives


def test_a_member_never_samples_an_experience_it_did_not_admit():
    K, N = 5, 300
    buf = BootstrapReplay(N, D, K, 0.5)
    rng = np.random.default_rng(4)
    _add(buf, 0, N, rng)
    seen = [set() for _ in range(K)]
    for _ in range(50):
        batch = buf.sample(64, rng)
        assert batch.obs.shape == (K, 64, D)
        for k in range(K):
            ids = batch.obs[k, :, 0].astype(int)
            assert buf.admitted[ids, k].all()
            seen[k].update(ids.tolist())
    for k in range(K):  # and it does sample (nearly) all of its own
        assert len(seen[k]) > 0.95 * buf.count[k]


def test_a_member_never_learns_from_a_masked_out_experience():
    """Same state, terminal transitions: member 0 admits only reward +1, member 1 only -1,
    member 2 both. Their Q(s, a) converge to +1, -1 and 0."""
    cfg = DQNConfig(batch_size=32, learning_rate=1e-2, target_update=10**6)
    rpf = RPFConfig(members=3, prior_scale=1.0, p_add=0.5)
    net = build_ensemble(cfg, rpf, seed=0, ego_dim=4, car_features=6, n_cars=4, n_actions=2)
    learner = DQNLearner(cfg, net)
    buf = BootstrapReplay(200, D, 3, rpf.p_add)
    reward = np.where(np.arange(200) % 2 == 0, 1.0, -1.0).astype(np.float32)
    admit = np.stack([reward > 0, reward < 0, np.ones(200, bool)], axis=1)
    obs = np.full((200, D), 0.3, np.float32)
    buf.add_batch(
        obs, np.zeros(200, np.int64), reward, obs, np.ones(200, np.float32), None, admit=admit
    )
    rng = np.random.default_rng(5)
    for _ in range(400):
        learner.update(buf.sample(32, rng))
    with torch.no_grad():
        q = ensemble_q(net, torch.from_numpy(obs[:1]), 3)[:, 0, 0].numpy()
    np.testing.assert_allclose(q, [1.0, -1.0, 0.0], atol=0.15)


# --- randomized prior (C.4) ----------------------------------------------------------------------


def _ensemble(beta, seed=0, K=4):
    rpf = RPFConfig(members=K, prior_scale=beta)
    return build_ensemble(paper_c_config(), rpf, seed, 4, 6, 4, 2)


def test_q_is_trainable_plus_beta_times_prior_and_the_prior_is_a_different_network():
    x = torch.from_numpy(np.random.default_rng(6).normal(size=(4, 9, D)).astype(np.float32))
    net0, net3 = _ensemble(0.0), _ensemble(3.0)
    with torch.no_grad():
        f, p = net0.trainable(x), net0.prior(x)
        torch.testing.assert_close(net0(x), f)
        torch.testing.assert_close(net3(x), f + 3.0 * p)  # same seed: same f and p
    assert p.abs().mean() > 0.01 and not torch.allclose(f, p)
    fa, pa = member(net0.trainable, 0).state_dict(), member(net0.prior, 0).state_dict()
    assert not any(torch.equal(fa[n], pa[n]) for n in fa)  # prior seeded apart from f
    other = _ensemble(1.0, seed=1)
    assert not torch.equal(other.prior.head.value.weight, net3.prior.head.value.weight)


def test_the_prior_is_fixed_not_trained_and_not_optimised():
    cfg = paper_c_config(batch_size=16, learning_rate=1e-2, target_update=5, learning_starts=0)
    net = _ensemble(1.0)
    learner = DQNLearner(cfg, net)
    prior0 = {n: v.clone() for n, v in net.prior.state_dict().items()}
    f0 = {n: v.clone() for n, v in net.trainable.state_dict().items()}
    optimised = {id(p) for g in learner.optimizer.param_groups for p in g["params"]}
    assert optimised == {id(p) for p in net.trainable.parameters()}
    assert not any(p.requires_grad for p in net.prior.parameters())
    buf = BootstrapReplay(256, D, 4, 0.5)
    rng = np.random.default_rng(7)
    obs = rng.normal(size=(256, D)).astype(np.float32)
    buf.add_batch(
        obs,
        rng.integers(0, 2, 256),
        rng.normal(size=256).astype(np.float32),
        rng.normal(size=(256, D)).astype(np.float32),
        np.zeros(256, np.float32),
        rng,
    )
    net.train()
    assert not net.prior.training
    for _ in range(12):
        learner.update(buf.sample(16, rng))
    assert all(torch.equal(net.prior.state_dict()[n], v) for n, v in prior0.items())
    assert all(torch.equal(learner.target.prior.state_dict()[n], v) for n, v in prior0.items())
    assert all(p.grad is None for p in net.prior.parameters())
    assert not all(torch.equal(net.trainable.state_dict()[n], v) for n, v in f0.items())


# --- acting (Algorithm 2 lines 7-9) --------------------------------------------------------------


def test_thompson_acting_follows_the_member_drawn_for_the_episode():
    rng = np.random.default_rng(8)
    q = rng.normal(size=(5, 6, 3))
    nu = draw_acting_members(rng, 5, None, np.ones(6, bool))
    a = thompson_actions(q, nu)
    np.testing.assert_array_equal(a, q[nu, np.arange(6)].argmax(-1))
    new = np.array([True, False, False, True, False, False])
    nu2 = draw_acting_members(rng, 5, nu, new)
    np.testing.assert_array_equal(nu2[~new], nu[~new])  # kept within an episode
    draws = draw_acting_members(rng, 5, None, np.ones(10_000, bool))
    assert np.all(np.abs(np.bincount(draws, minlength=5) / 10_000 - 0.2) < 0.02)
    mask = np.ones((6, 3), bool)
    mask[np.arange(6), a] = False  # the greedy action of the drawn member is unavailable
    assert not np.any(thompson_actions(q, nu, mask) == a)


def test_rpf_config_validation_and_paper_c_values():
    assert RPFConfig() == RPFConfig(members=10, prior_scale=1.0, p_add=0.5)
    c = paper_c_config()
    got = (c.batch_size, c.learning_rate, c.gamma, c.replay_size, c.target_update)
    assert got == (32, 5e-4, 0.99, 500_000, 20_000)
    assert c.huber and c.huber_delta == 10.0 and c.dueling and c.car_hidden == (32, 16)
    with pytest.raises(ValueError):
        RPFConfig(p_add=0.0)
    with pytest.raises(ValueError, match="admitted no experience"):
        BootstrapReplay(10, D, 2, 0.5).sample(4, np.random.default_rng(0))
    net = build_network(c, 4, 6, 4, 2)
    assert [tuple(layer.weight.shape) for layer in net.car.body.layers] == [(6, 32), (32, 16)]
