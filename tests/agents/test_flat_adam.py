"""FlatAdam: torch's fused Adam step over flat buffers gives torch's numbers and state layout."""

import copy

import pytest
import torch

from tram.agents.dqn import DQNConfig, build_network
from tram.agents.dqn.flat_adam import FlatAdam


def _pair():
    torch.manual_seed(0)
    a = build_network(DQNConfig(), 4, 2, 4)
    return a, copy.deepcopy(a)


def _steps(net, opt, x, n):
    for _ in range(n):
        opt.zero_grad(set_to_none=True)
        (net(x) ** 2).mean().backward()
        opt.step()


def test_flat_adam_takes_torchs_fused_adam_steps_exactly():
    a, b = _pair()
    x = torch.randn(300, 12)
    ref = torch.optim.Adam(a.parameters(), lr=1e-3, fused=True)
    flat = FlatAdam(b.parameters(), lr=1e-3)
    _steps(a, ref, x, 25)
    _steps(b, flat, x, 25)
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(p, q)
    moved = next(iter(b.parameters()))
    assert moved.untyped_storage().data_ptr() == flat._flat.untyped_storage().data_ptr()
    assert moved.grad.untyped_storage().data_ptr() == flat._grad.untyped_storage().data_ptr()


def test_flat_adam_state_dict_is_torchs_both_ways():
    a, b = _pair()
    x = torch.randn(64, 12)
    ref = torch.optim.Adam(a.parameters(), lr=1e-3, fused=True)
    flat = FlatAdam(b.parameters(), lr=1e-3)
    _steps(a, ref, x, 5)
    _steps(b, flat, x, 5)
    # torch -> flat: a fresh FlatAdam resumes torch's moments and step count
    a2, b2 = copy.deepcopy(a), copy.deepcopy(a)
    ref2 = torch.optim.Adam(a2.parameters(), lr=1e-3, fused=True)
    ref2.load_state_dict(ref.state_dict())
    flat2 = FlatAdam(b2.parameters(), lr=1e-3)
    flat2.load_state_dict(ref.state_dict())
    assert float(flat2._step) == 5.0
    _steps(a2, ref2, x, 3)
    _steps(b2, flat2, x, 3)
    for p, q in zip(a2.parameters(), b2.parameters(), strict=True):
        assert torch.equal(p, q)
    # flat -> torch: torch's Adam loads the flat optimiser's state as its own
    sd = flat.state_dict()
    assert len(sd["state"]) == len(list(b.parameters()))
    assert all(float(s["step"]) == 5.0 for s in sd["state"].values())
    ref3 = torch.optim.Adam(copy.deepcopy(b).parameters(), lr=1e-3, fused=True)
    ref3.load_state_dict(sd)
    for s3, s in zip(ref3.state.values(), flat.state.values(), strict=True):
        assert torch.equal(s3["exp_avg_sq"], s["exp_avg_sq"])


def test_flat_adam_before_any_step_and_its_limits():
    _, b = _pair()
    flat = FlatAdam(b.parameters(), lr=1e-3)
    assert flat.state_dict()["state"] == {}
    flat.load_state_dict(flat.state_dict())
    assert float(flat._step) == 0.0
    with pytest.raises(ValueError, match="one parameter group"):
        FlatAdam(b.parameters(), lr=1e-3, amsgrad=True)
    with pytest.raises(ValueError, match="no closure"):
        flat.step(lambda: 0.0)
