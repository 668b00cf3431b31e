"""Paper A's network (eqs. A.9-A.14): shapes, the shared car layers W1, W2 and per-car W_3i,
absent cars fed as -1, the ego split of xi_i / xi_5, the fully connected ablation, dropout,
the LSTM's resets, and stacking into seed groups."""

from __future__ import annotations

import pytest
import torch

from tram.agents.dqn.members import member, stack
from tram.agents.paper_a.config import DRQNConfig, PaperAConfig
from tram.agents.paper_a.network import (
    LSTMLayer,
    PaperANet,
    RecurrentPaperANet,
    align_windows,
    build_paper_a_network,
)
from tram.sim.layout import ObservationLayout

EGO, F_, N, A = 3, 6, 4, 6  # Paper C's layout: 3 ego features, 4 cars of 6, 6 actions
D = EGO + N * F_
LAYOUT = ObservationLayout(EGO, N, F_, ("e0", "e1", "e2"), tuple(f"c{i}" for i in range(F_)))


def obs(*lead: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(*lead, D, generator=g) * 2 - 1


def permute_cars(o: torch.Tensor, perm: list[int]) -> torch.Tensor:
    cars = o[..., EGO:].unflatten(-1, (N, F_))[..., perm, :]
    return torch.cat([o[..., :EGO], cars.flatten(-2)], -1)


def net(**kw) -> PaperANet:
    torch.manual_seed(0)
    return PaperANet(EGO, F_, N, A, **kw)


def test_shapes_over_any_leading_axes():
    n = net()
    assert n(obs(5)).shape == (5, A)
    assert n(obs(2, 3)).shape == (2, 3, A)
    assert n.features(obs(5)).shape == (5, 64)
    r = RecurrentPaperANet(EGO, F_, N, A, lstm_hidden=8)
    q, (h, c) = r(obs(2, 5))  # (B, T, D)
    assert q.shape == (2, 5, A) and h.shape == c.shape == (2, 8)
    assert r.window_q(obs(2, 5), torch.zeros(2, 5, dtype=torch.bool), 2).shape == (2, 2, A)
    q1, (h1, _) = r.step(obs(7))
    assert q1.shape == (7, A) and h1.shape == (7, 8)
    reset = torch.zeros(2, 3, 5, dtype=torch.bool)
    reset[..., 2] = True
    q2, (h2, _) = r(obs(2, 3, 5), reset)  # more leading axes, the step-by-step path
    assert q2.shape == (2, 3, 5, A) and h2.shape == (2, 3, 8)
    assert r.step(obs(2, 3))[0].shape == (2, 3, A)


def test_car_layers_are_shared_and_each_slot_keeps_its_own_w3():
    n = net()
    # W1, W2 (A.9, A.10) are one pair of layers whatever the number of cars
    assert [tuple(lay.weight.shape) for lay in n.car.layers] == [(EGO + F_, 32), (32, 32)]
    o, perm = obs(8), [2, 0, 3, 1]
    xi, _ = n.car_inputs(o)
    xi_p, _ = n.car_inputs(permute_cars(o, perm))
    # each car's encoding h2_i moves with the car: the same weights see every slot
    torch.testing.assert_close(n.car(xi_p), n.car(xi)[:, perm])
    # ... and W_3i (A.12) tells the slots apart: Q depends on which slot holds which car
    assert not torch.allclose(n(permute_cars(o, perm)), n(o))
    # with the same W_3i for every slot, the network is blind to the slot order
    w = n.joint.layers[0].weight  # rows: [h_ego (16), h2_1 (32), ..., h2_4 (32)]
    with torch.no_grad():
        for i in range(1, N):
            w[16 + 32 * i : 16 + 32 * (i + 1)] = w[16:48]
    torch.testing.assert_close(n(permute_cars(o, perm)), n(o))


def test_an_absent_car_is_minus_one_in_every_feature_of_its_input():
    n = net()
    o = obs(4)
    o[:, EGO + F_ : EGO + 2 * F_] = -1.0  # car slot 1 absent
    xi, _ = n.car_inputs(o)
    assert (xi[:, 1] == -1.0).all()  # the ego part of xi_1 too (§6.3)
    assert (xi[:, 0, :EGO] == o[:, :EGO]).all() and (xi[:, 0, EGO:] == o[:, EGO : EGO + F_]).all()
    o2 = o.clone()
    o2[:, :EGO] += 0.3  # the ego changes: the absent car's encoding does not
    torch.testing.assert_close(n.car(n.car_inputs(o2)[0])[:, 1], n.car(xi)[:, 1])


def test_car_ego_dim_splits_the_ego_features_between_cars_and_ego_branch():
    n = net(car_ego_dim=2)  # ego[:2] into every xi_i (A.9), ego[2:] into xi_5 (A.11)
    assert n.car.layers[0].weight.shape[0] == 2 + F_ and n.ego.layers[0].weight.shape[0] == 1
    o = obs(4)
    xi, xi_ego = n.car_inputs(o)
    assert torch.equal(xi_ego, o[:, 2:3]) and torch.equal(xi[:, 0, :2], o[:, :2])
    with pytest.raises(ValueError, match="car_ego_dim must be -1 or in \\[0, 2\\]"):
        net(car_ego_dim=3)


def test_fully_connected_ablation_is_one_dense_network_over_the_observation():
    n = net(shared=False)
    assert not hasattr(n, "car") and n.body.layers[0].weight.shape == (D, N * 32)
    assert n(obs(5)).shape == (5, A)
    # no weight is shared: a car's features reach the first layer through its own rows
    assert sum(p.numel() for p in n.parameters()) > sum(p.numel() for p in net().parameters())


def test_dropout_is_on_in_training_mode_only():
    assert not any(isinstance(m, torch.nn.Dropout) for m in net().modules())
    n = net(dropout=0.5)
    o = obs(16)
    n.train()
    assert not torch.equal(n(o), n(o))
    n.eval()
    assert torch.equal(n(o), n(o))


def test_dropout_sits_in_the_sub_networks_and_in_h3_only_with_dropout_joint():
    def rates(m):
        return [s.drop.p if s.drop is not None else 0.0 for s in (m.car, m.ego, m.joint)]

    assert rates(net(dropout=0.2)) == [0.2, 0.2, 0.0]  # A.9-A.11 only
    assert rates(net(dropout=0.2, dropout_joint=True)) == [0.2, 0.2, 0.2]
    fc = net(dropout=0.2, shared=False)
    assert fc.body.drop.p == 0.2 and fc.joint.drop is None
    built = build_paper_a_network(PaperAConfig(dropout=0.3, dropout_joint=True), LAYOUT, A)
    assert rates(built) == [0.3, 0.3, 0.3]


def test_lstm_reset_makes_the_output_independent_of_the_steps_before():
    torch.manual_seed(0)
    lstm = LSTMLayer(5, 7)
    x = torch.randn(3, 6, 5)
    reset = torch.zeros(3, 6, dtype=torch.bool)
    reset[0, 2] = reset[1, 5] = True  # batch row 0 starts an episode at step 2, row 1 at 5
    out, _ = lstm(x, reset=reset)
    alone0, _ = lstm(x[0:1, 2:])  # row 0 from step 2 on, from a zero state
    torch.testing.assert_close(out[0, 2:], alone0[0])
    torch.testing.assert_close(out[1, 5:], lstm(x[1:2, 5:])[0][0])
    torch.testing.assert_close(out[2], lstm(x[2:3])[0][0])  # no reset: the whole sequence
    assert not torch.allclose(out[0, 2:], lstm(x[0:1])[0][0, 2:])  # the reset matters
    # a step at a time carries the same state as the sequence
    r = RecurrentPaperANet(EGO, F_, N, A, lstm_hidden=8)
    seq = obs(2, 4)
    q_seq, _ = r(seq)
    state = None
    for t in range(4):
        q_t, state = r.step(seq[:, t], state)
        torch.testing.assert_close(q_t, q_seq[:, t])


def test_windows_shifted_to_their_last_reset_give_the_masked_lstm_q():
    r = RecurrentPaperANet(EGO, F_, N, A, lstm_hidden=8)
    x = obs(6, 5)
    reset = torch.zeros(6, 5, dtype=torch.bool)
    reset[1, 1] = reset[2, 3] = reset[3, 1] = reset[3, 2] = True  # row 3: its last reset wins
    masked, _ = r(x, reset)  # the step-by-step masked LSTM over the unshifted windows
    torch.testing.assert_close(r.window_q(x, reset, 2), masked[:, -2:])
    torch.testing.assert_close(r.window_q(x, reset, 1), masked[:, -1:])
    aligned, at = align_windows(x, reset, 2)
    assert at.tolist() == [[3, 4], [2, 3], [0, 1], [1, 2], [3, 4], [3, 4]]
    torch.testing.assert_close(aligned[2, :2], x[2, 3:])  # the tail repeats the last step
    assert (aligned[2, 2:] == x[2, -1]).all()


def test_networks_stack_into_seed_groups_member_by_member():
    torch.manual_seed(1)
    nets = [RecurrentPaperANet(EGO, F_, N, A, lstm_hidden=8) for _ in range(2)]
    group = stack(nets)
    x = obs(2, 3, 4)  # (K, B, T, D)
    reset = torch.zeros(2, 3, 4, dtype=torch.bool)
    reset[0, 1, 2] = reset[1, 0, 1] = True
    q, _ = group(x)
    q_reset, _ = group(x, reset)  # the step-by-step path with a member axis
    q_step, _ = group.step(x[:, :, 0])
    for k in range(2):
        torch.testing.assert_close(q[k], nets[k](x[k])[0])
        torch.testing.assert_close(q_reset[k], nets[k](x[k], reset[k])[0])
        torch.testing.assert_close(q_step[k], nets[k].step(x[k, :, 0])[0])
        torch.testing.assert_close(member(group, k)(x[k])[0], nets[k](x[k])[0])


def test_build_reads_the_config():
    dqn = build_paper_a_network(PaperAConfig(car_hidden=(8, 4), dropout=0.0), LAYOUT, A)
    assert type(dqn) is PaperANet and dqn.car.out_dim == 4
    drqn = build_paper_a_network(DRQNConfig(lstm_hidden=5, shared=False), LAYOUT, A)
    assert isinstance(drqn, RecurrentPaperANet) and drqn.lstm.hidden == 5 and not drqn.shared
