"""One learner over a member axis: member k of a group of 5 learns exactly what the single
learner with seed k learns from the same data.

The comparison runs in float64, where the only differences are summation order inside the
batched and the single matmuls (about 1e-16 per step); 300 Adam steps keep them below 1e-9.
In float32 the same differences start at 1e-7 and Adam amplifies them (its step divides by
sqrt(v)), so the float32 check is short and loose.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBatch, build_network
from tram.agents.dqn.learner import clip_grad_norm_per_member_
from tram.agents.grouped import build_group, member

SEEDS = (4, 9, 1, 23, 16)
EGO, FEATS, CARS, ACTIONS = 4, 2, 3, 2


def _batches(seed: int, steps: int, batch: int, scale: float, dtype) -> list[ReplayBatch]:
    """Member-specific data; `scale` sets the size of the rewards (and so of the gradients)."""
    rng = np.random.default_rng(1000 + seed)
    dim = EGO + CARS * FEATS
    out = []
    for _ in range(steps):
        obs = rng.normal(size=(batch, dim))
        out.append(
            ReplayBatch(
                obs=obs.astype(dtype),
                action=rng.integers(0, ACTIONS, batch),
                reward=(scale * rng.normal(size=batch)).astype(dtype),
                next_obs=rng.normal(size=(batch, dim)).astype(dtype),
                terminated=(rng.random(batch) < 0.2).astype(dtype),
            )
        )
    return out


def _stack(batches: list[ReplayBatch]) -> ReplayBatch:
    return ReplayBatch(
        *(
            np.stack([getattr(b, f) for b in batches])
            for f in ("obs", "action", "reward", "next_obs", "terminated")
        )
    )


def _run_both(cfg: DQNConfig, steps: int, dtype, scales):
    make = lambda: build_network(cfg, EGO, FEATS, CARS, ACTIONS)
    to = (lambda n: n.double()) if dtype == np.float64 else (lambda n: n)
    data = [_batches(s, steps, cfg.batch_size, sc, dtype) for s, sc in zip(SEEDS, scales)]
    singles = []
    for s, batches in zip(SEEDS, data):
        torch.manual_seed(s)
        learner = DQNLearner(cfg, to(make()))
        losses = [learner.update(b) for b in batches]
        singles.append((learner, losses))
    group = DQNLearner(cfg, to(build_group(make, SEEDS)))
    assert group.members == len(SEEDS)
    group_losses = np.array([group.update(_stack(list(bs))) for bs in zip(*data)])
    return singles, group, group_losses


def _assert_members_equal(singles, group, group_losses, atol):
    for k, (single, losses) in enumerate(singles):
        for which in ("online", "target"):
            got = member(getattr(group, which), k).state_dict()
            want = getattr(single, which).state_dict()
            for name in want:
                torch.testing.assert_close(
                    got[name], want[name], rtol=0, atol=atol, msg=f"{which} {name} k={k}"
                )
        np.testing.assert_allclose(group_losses[:, k], losses, rtol=1e-6, atol=atol)


@pytest.mark.parametrize("variant", ["mse, clipped", "dueling, huber, clipped", "max target, mse"])
def test_member_k_of_a_group_equals_the_single_learner_with_seed_k(variant):
    cfg = DQNConfig(
        batch_size=16,
        learning_rate=3e-3,
        target_update=50,
        max_grad_norm=1.0,
        dueling="dueling" in variant,
        huber="huber" in variant,
        huber_delta=1.0,
        double="max target" not in variant,
    )
    # members 1 and 3 get large rewards: their gradient norms exceed max_grad_norm and are
    # clipped, the others' are not; a global clip over the group would scale them all.
    singles, group, losses = _run_both(cfg, 300, np.float64, scales=(0.1, 30.0, 0.1, 30.0, 1.0))
    _assert_members_equal(singles, group, losses, atol=1e-9)
    first = singles[0][0].online.state_dict()
    assert any(not torch.allclose(member(group.online, 1).state_dict()[n], first[n]) for n in first)
    assert group.grad_steps == 300 and all(s.grad_steps == 300 for s, _ in singles)


def test_float32_group_matches_single_learners_over_a_short_run():
    cfg = DQNConfig(batch_size=32, learning_rate=1e-3, target_update=20, max_grad_norm=5.0)
    singles, group, losses = _run_both(cfg, 40, np.float32, scales=(1.0,) * 5)
    _assert_members_equal(singles, group, losses, atol=1e-4)


def test_gradient_clipping_is_per_member():
    w = torch.zeros(3, 2, 2, requires_grad=True)
    b = torch.zeros(3, 2, requires_grad=True)
    w.grad = torch.zeros(3, 2, 2)
    w.grad[0, 0, 0], w.grad[1, 0, 0] = 3.0, 0.1
    b.grad = torch.tensor([[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    norms = clip_grad_norm_per_member_([w, b], max_norm=1.0)
    torch.testing.assert_close(norms, torch.tensor([5.0, 0.1, 0.0]))
    torch.testing.assert_close(w.grad[0, 0, 0], torch.tensor(3.0 / (5.0 + 1e-6)))  # to norm 1
    torch.testing.assert_close(b.grad[0, 0], torch.tensor(4.0 / (5.0 + 1e-6)))
    assert w.grad[1, 0, 0] == pytest.approx(0.1)  # below the limit: untouched


def test_group_target_networks_are_copied_together_every_n_grad_steps():
    cfg = DQNConfig(batch_size=8, learning_rate=1e-2, target_update=3)
    make = lambda: build_network(cfg, EGO, FEATS, CARS, ACTIONS)
    learner = DQNLearner(cfg, build_group(make, (0, 1, 2)))
    data = [_batches(s, 4, 8, 1.0, np.float32) for s in (0, 1, 2)]
    init = [p.clone() for p in learner.target.parameters()]
    same = lambda a, b: all(torch.equal(x, y) for x, y in zip(a, b))
    for t in range(4):
        learner.update(_stack([d[t] for d in data]))
        if t < 2:
            assert same(learner.target.parameters(), init)
        if t == 2:
            assert same(learner.target.parameters(), learner.online.parameters())
    assert not same(learner.target.parameters(), learner.online.parameters())
