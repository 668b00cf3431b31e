"""The learner's hand-written gradient (CarSetNet.forward_cached / backward_cached) against autograd."""

import copy

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBuffer, build_network
from tram.agents.dqn.members import build_group
from tram.agents.paper_d.qpf_network import build_particle_network


def _learners(cfg: DQNConfig, K: int | None):
    make = lambda: build_network(cfg, 4, 2, 4)  # noqa: E731
    net = make() if K is None else build_group(make, list(range(K)))
    by_hand, autograd = DQNLearner(cfg, copy.deepcopy(net)), DQNLearner(cfg, copy.deepcopy(net))
    assert by_hand.manual_backward
    autograd.manual_backward = False
    return by_hand, autograd


def _buffer(K: int | None, n: int = 400) -> ReplayBuffer:
    rng = np.random.default_rng(1)
    lead, dim = (() if K is None else (K,)), 12
    buf = ReplayBuffer(n, dim, 2, members=K)
    buf.add_batch(
        rng.normal(size=lead + (n, dim)).astype(np.float32),
        rng.integers(0, 2, lead + (n,)),
        rng.normal(size=lead + (n,)).astype(np.float32),
        rng.normal(size=lead + (n, dim)).astype(np.float32),
        (rng.random(lead + (n,)) < 0.2).astype(np.float32),
        rng.random(lead + (n, 2)) < 0.7,
    )
    return buf


@pytest.mark.parametrize("K", [None, 3])
@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"huber": True, "huber_delta": 0.5},
        {"double": False},
        {"q_masking": True, "max_grad_norm": 0.5},
        {"ego_hidden": (8, 6), "car_hidden": (5, 7), "joint_hidden": (9, 11)},
        {"ego_hidden": (), "car_hidden": ()},
    ],
)
def test_update_by_hand_follows_autograd(kw, K):
    # batch 37: 2 / B is not a power of two, so the loss gradient rounds as it may
    cfg = DQNConfig(batch_size=37, target_update=7, learning_rate=1e-2, **kw)
    by_hand, autograd = _learners(cfg, K)
    buf, rng = _buffer(K), np.random.default_rng(2)
    start = copy.deepcopy(by_hand.online.state_dict())
    for _ in range(30):  # several target syncs; a wrong gradient moves the weights apart fast
        batch = buf.sample(cfg.batch_size, rng)
        np.testing.assert_allclose(by_hand.update(batch), autograd.update(batch), rtol=1e-5)
    for net in ("online", "target"):
        a, b = getattr(by_hand, net).state_dict(), getattr(autograd, net).state_dict()
        for name in a:
            torch.testing.assert_close(a[name], b[name], rtol=1e-5, atol=1e-6)
    moved = by_hand.online.state_dict()
    assert all(not torch.equal(moved[n], start[n]) for n in moved)  # every layer learned


def test_forward_cached_is_forward():
    torch.manual_seed(0)
    net = build_network(DQNConfig(), 4, 2, 4)
    x = torch.randn(9, 12)
    with torch.no_grad():
        torch.testing.assert_close(net.forward_cached(x)[0], net(x), rtol=0, atol=0)


@pytest.mark.parametrize(
    "kw", [{"dropout": 0.1}, {"dueling": True}, {"car_reduce": "max"}, {"empty_cars": "mask"}]
)
def test_other_networks_keep_autograd(kw):
    cfg = DQNConfig(**kw)
    assert not DQNLearner(cfg, build_network(cfg, 4, 2, 4)).manual_backward
    assert DQNLearner(DQNConfig(), build_network(DQNConfig(), 4, 2, 4)).manual_backward
    qpf = build_particle_network(DQNConfig(), 4, 2, 4, 2, 3)
    assert not DQNLearner(DQNConfig(), qpf).manual_backward
