"""InputScaler (tram/sim/scaling.py): scaled ego and present-car features, absent slots kept,
any leading shape, dict round trip; the DQN family imports it from tram.agents.dqn.network."""

from __future__ import annotations

import numpy as np

from tram.sim.scaling import InputScaler


def test_the_dqn_network_module_re_exports_the_scaler():
    from tram.agents.dqn import InputScaler as from_dqn
    from tram.agents.dqn.network import InputScaler as from_network

    assert from_dqn is from_network is InputScaler


def test_input_scaler_keeps_absent_slots_at_minus_one():
    s = InputScaler((10.0, 2.0), (50.0, 5.0), 2)
    obs = np.array([[5.0, 1.0, 25.0, 5.0, -1.0, -1.0]], np.float32)
    np.testing.assert_allclose(s(obs), [[0.5, 0.5, 0.5, 1.0, -1.0, -1.0]])
    assert InputScaler.from_dict(s.to_dict()) == s


def test_input_scaler_round_trips_its_absent_value():
    s = InputScaler((2.0,), (4.0, 8.0), 2, absent_value=0.0)
    back = InputScaler.from_dict(s.to_dict())
    assert back == s
    obs = np.array([[2.0, 4.0, 8.0, 0.0, 0.0]], np.float32)  # car 2 absent (all 0.0)
    np.testing.assert_array_equal(back(obs), [[1.0, 1.0, 1.0, 0.0, 0.0]])
    old = {k: v for k, v in s.to_dict().items() if k != "absent_value"}  # written before it
    assert InputScaler.from_dict(old).absent_value == -1.0


def test_the_input_scaler_takes_any_leading_shape():
    s = InputScaler((2.0,), (4.0, 8.0), 2)
    one = np.array([2.0, 4.0, 8.0, -1.0, -1.0], np.float32)
    np.testing.assert_array_equal(s(one), [1.0, 1.0, 1.0, -1.0, -1.0])  # a single observation
    two = np.array([4.0, 8.0, 16.0, -1.0, -1.0], np.float32)
    stack = np.stack([np.stack([one, two])] * 3)  # (K, E, D) = (3, 2, 5)
    assert s(stack).shape == (3, 2, 5)
    np.testing.assert_array_equal(s(stack)[:, 1], [[2.0, 2.0, 2.0, -1.0, -1.0]] * 3)
