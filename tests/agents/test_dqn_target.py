"""One learner update against hand-computed values, with a target network that differs from the
online one (Paper D, Algorithm 5 and eq. D.22).

A fresh learner's target network is a copy of the online one, so a target computed with the
wrong network gives the same number; here the target table is overwritten first.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from tram.agents.dqn import DQNConfig, DQNLearner, ReplayBatch


class TableQ(nn.Module):
    """Q(s, .) = table[s] for the integer state id in obs[:, 0]; the table is the parameter."""

    def __init__(self, table):
        super().__init__()
        self.table = nn.Parameter(torch.tensor(table, dtype=torch.float32))

    def forward(self, obs):
        return self.table[obs[:, 0].long()]


ONLINE = [[1.0, 2.0], [4.0, 0.0], [0.0, 9.0]]
TARGET = [[5.0, 3.0], [7.0, 6.0], [2.0, 1.0]]
# transitions (s, a, r, s', terminated)
S, A, R, S1, DONE = [0, 1, 2], [0, 1, 1], [1.0, -1.0, 0.5], [1, 2, 0], [0.0, 0.0, 1.0]
GAMMA = 0.5


def _batch(mask=None) -> ReplayBatch:
    col = lambda x: np.array(x, np.float32)[:, None]
    return ReplayBatch(
        obs=col(S),
        action=np.array(A, np.int64),
        reward=np.array(R, np.float32),
        next_obs=col(S1),
        terminated=np.array(DONE, np.float32),
        next_mask=mask,
    )


@pytest.fixture(params=[True, False], ids=["one-pass", "two-pass"])
def concat(request):
    """The learner's two target computations: one online pass over [s; s'] or td_targets."""
    return request.param


def _learner(concat: bool = True, **cfg) -> DQNLearner:
    torch.manual_seed(0)
    config = DQNConfig(**{"gamma": GAMMA, "learning_rate": 0.01, "target_update": 1000, **cfg})
    net = TableQ(ONLINE)
    net.concat_double_forward = concat
    learner = DQNLearner(config, net)
    with torch.no_grad():
        learner.target.table.copy_(torch.tensor(TARGET))  # target != online
    return learner


# By hand: online Q(s, a) = 1, 0, 9.
# s' = 1: a* = argmax online = 0, Q_target(1, 0) = 7 -> y = 1 + 0.5 * 7 = 4.5
# s' = 2: a* = 1, Q_target(2, 1) = 1 -> y = -1 + 0.5 * 1 = -0.5
# s' = 0 is terminal -> y = 0.5
# errors q - y = -3.5, 0.5, 8.5; squared 12.25, 0.25, 72.25; mean 28.25.
# (Q_online(s', a*) would give y = 3, 3.5; max of the target 4.5, 0.)
MSE = (12.25 + 0.25 + 72.25) / 3


def test_double_target_takes_the_target_networks_value_at_the_online_argmax(concat):
    assert _learner(concat).update(_batch()) == pytest.approx(MSE, rel=1e-6)


def test_plain_target_is_the_max_of_the_target_network(concat):
    # double = False (eq. D.6): y = 4.5, -1 + 0.5 * 2 = 0, 0.5 -> errors -3.5, 0, 8.5
    loss = _learner(concat, double=False).update(_batch())
    assert loss == pytest.approx((12.25 + 0.0 + 72.25) / 3, rel=1e-6)


def test_huber_loss_by_hand(concat):
    # delta = 1: |e| <= 1 -> e^2 / 2, else |e| - 1/2: 3.0, 0.125, 8.0 -> mean 11.125 / 3
    loss = _learner(concat, huber=True, huber_delta=1.0).update(_batch())
    assert loss == pytest.approx((3.0 + 0.125 + 8.0) / 3, rel=1e-6)
    # delta = 2 (not torch's default 1): 2 (|e| - 1) = 5.0, 15.0 and 0.5^2 / 2 = 0.125
    loss = _learner(concat, huber=True, huber_delta=2.0).update(_batch())
    assert loss == pytest.approx((5.0 + 0.125 + 15.0) / 3, rel=1e-6)


def test_q_masking_restricts_the_argmax_of_the_target(concat):
    # s' = 2 with only action 0 available: a* = 0, y = -1 + 0.5 * 2 = 0 -> error 0
    mask = np.array([[True, True], [True, False], [True, True]])
    loss = _learner(concat, q_masking=True).update(_batch(mask))
    assert loss == pytest.approx((12.25 + 0.0 + 72.25) / 3, rel=1e-6)
    # without q_masking in the config the mask is ignored
    assert _learner(concat).update(_batch(mask)) == pytest.approx(MSE, rel=1e-6)


def test_gradient_step_moves_the_taken_actions_values_towards_their_targets():
    # Adam's first step is lr * g / (|g| + eps) = lr * sign(g) per entry with a gradient
    learner = _learner()
    learner.update(_batch())
    got = learner.online.table.detach().numpy()
    expect = np.array(ONLINE)
    expect[0, 0] += 0.01  # q < y: value goes up
    expect[1, 1] -= 0.01  # q > y: down
    expect[2, 1] -= 0.01
    np.testing.assert_allclose(got, expect, atol=1e-6)
    np.testing.assert_array_equal(learner.target.table.detach().numpy(), TARGET)  # untouched
    assert learner.grad_steps == 1


def test_gradient_clipping_scales_the_step_not_its_sign():
    # with Adam the first step is lr * sign(g) whatever the gradient's scale: clipping keeps it
    learner = _learner(max_grad_norm=1e-3)
    learner.update(_batch())
    assert learner.online.table.detach().numpy()[0, 0] == pytest.approx(1.01, abs=1e-6)


def test_target_is_a_hard_copy_every_target_update_steps():
    learner = _learner(target_update=2)
    learner.update(_batch())
    np.testing.assert_array_equal(learner.target.table.detach().numpy(), TARGET)
    learner.update(_batch())
    assert learner.grad_steps == 2
    np.testing.assert_array_equal(
        learner.target.table.detach().numpy(), learner.online.table.detach().numpy()
    )
    assert not np.array_equal(learner.target.table.detach().numpy(), TARGET)
    assert not learner.target.table.requires_grad


def test_second_update_uses_the_updated_online_network():
    # after one step online Q(s, a) = 1.01, -0.01, 8.99, and the argmax at s' = 1, 2 is unchanged
    learner = _learner()
    learner.update(_batch())
    e = np.array([1.01 - 4.5, -0.01 + 0.5, 8.99 - 0.5])
    assert learner.update(_batch()) == pytest.approx(float(np.mean(e * e)), rel=1e-5)
