"""QPF's network (Paper D Fig. 3) as one batched operation over (batch x particles) computes
the definition, sum_m w_m Q(ego, cars_m), with the Fig. 2 network run once per particle:
same values, same gradients, alone and inside a seed group (member axis)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBatch
from tram.agents.grouped import build_group, member
from tram.agents.paper_d.qpf_network import ParticleSetNet, build_particle_network, per_particle_q

EGO, FEATS, CARS, M = 5, 4, 4, 7
VARIANTS = {
    "paper D (flatten, fill)": DQNConfig(),
    "mask, max pool, dueling": DQNConfig(empty_cars="mask", car_reduce="max", dueling=True),
    "mean pool, deeper": DQNConfig(
        car_reduce="mean", ego_hidden=(8, 6), car_hidden=(12, 10), joint_hidden=(16, 9)
    ),
}


def _net(cfg: DQNConfig, seed: int = 0, dtype=torch.float64) -> ParticleSetNet:
    torch.manual_seed(seed)
    net = build_particle_network(cfg, EGO, FEATS, CARS, 3, M).to(dtype)
    for p in net.parameters():  # larger weights than the init, so every relu both passes and cuts
        torch.nn.init.normal_(p, std=0.6)
    return net


def _obs(rng: np.random.Generator, lead: tuple[int, ...], normalised: bool = False) -> torch.Tensor:
    """Particle sets with absent cars (a whole slot absent in every particle, as the filter
    gives) and weights that need not sum to one."""
    x = rng.normal(size=lead + (EGO + M * (CARS * FEATS + 1),))
    cars = x[..., EGO : EGO + M * CARS * FEATS].reshape(lead + (M, CARS, FEATS))
    absent = rng.random(lead + (1, CARS)) < 0.35
    cars[np.broadcast_to(absent, lead + (M, CARS))] = -1.0
    w = rng.random(lead + (M,))
    x[..., -M:] = w / w.sum(-1, keepdims=True) if normalised else w
    return torch.from_numpy(x)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_batched_network_equals_the_per_particle_loop(name):
    net = _net(VARIANTS[name])
    x = _obs(np.random.default_rng(1), (6,))
    q, ref = net(x), per_particle_q(net, x)
    assert q.shape == (6, 3)
    assert ref.abs().max() > 0.5 and ref.std(0).min() > 1e-3  # not a constant
    torch.testing.assert_close(q, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_gradients_equal_the_per_particle_loop(name):
    net = _net(VARIANTS[name], seed=2)
    x = _obs(np.random.default_rng(3), (5,))
    g = torch.randn(5, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    grads = []
    for fn in (net.forward, lambda o: per_particle_q(net, o)):
        net.zero_grad()
        (fn(x) * g).sum().backward()
        grads.append({n: p.grad.clone() for n, p in net.named_parameters()})
    for n in grads[0]:
        assert grads[1][n].abs().max() > 0, n  # every parameter gets a gradient
        torch.testing.assert_close(grads[0][n], grads[1][n], rtol=1e-10, atol=1e-12, msg=n)


def test_float32_matches_the_loop_to_rounding():
    net = _net(DQNConfig(), dtype=torch.float32)
    x = _obs(np.random.default_rng(5), (4,), normalised=True).float()
    torch.testing.assert_close(net(x), per_particle_q(net, x), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_network_inside_a_seed_group(name):
    """build_group stacks K ParticleSetNets on a member axis; member k's Q and gradients are
    those of the single network built with seed k."""
    cfg, seeds = VARIANTS[name], (3, 8, 1)
    group = build_group(lambda: build_particle_network(cfg, EGO, FEATS, CARS, 3, M).double(), seeds)
    x = _obs(np.random.default_rng(6), (len(seeds), 4))
    q = group(x)
    assert q.shape == (len(seeds), 4, 3)
    g = torch.randn(q.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(7))
    (q * g).sum().backward()
    for k, s in enumerate(seeds):
        torch.manual_seed(s)
        single = build_particle_network(cfg, EGO, FEATS, CARS, 3, M).double()
        torch.testing.assert_close(q[k], per_particle_q(single, x[k]), rtol=1e-12, atol=1e-12)
        (per_particle_q(single, x[k]) * g[k]).sum().backward()
        for (n, p), (_, gp) in zip(single.named_parameters(), group.named_parameters()):
            torch.testing.assert_close(gp.grad[k], p.grad, rtol=1e-10, atol=1e-12, msg=n)
    torch.testing.assert_close(member(group, 1)(x[1]), q[1].detach())


def test_learner_runs_the_next_state_pass_apart_and_learns_the_same():
    """QPF's network asks the learner for a separate Q(s') pass (no backward through s'); the
    update is the one of the concatenated [s; s'] pass."""
    rng = np.random.default_rng(8)
    batches = [
        ReplayBatch(
            obs=_obs(rng, (16,), True).numpy(),
            action=rng.integers(0, 3, 16),
            reward=rng.normal(size=16),
            next_obs=_obs(rng, (16,), True).numpy(),
            terminated=(rng.random(16) < 0.2).astype(np.float64),
        )
        for _ in range(4)
    ]
    cfg = DQNConfig(target_update=2, learning_rate=1e-2)
    split, joint = DQNLearner(cfg, _net(cfg, 9)), DQNLearner(cfg, _net(cfg, 9))
    assert split._concat is False and ParticleSetNet.concat_double_forward is False
    joint._concat = True
    for b in batches:
        assert split.update(b) == pytest.approx(joint.update(b), rel=1e-9)
    for p, r in zip(split.online.parameters(), joint.online.parameters()):
        torch.testing.assert_close(p, r, rtol=1e-8, atol=1e-10)
