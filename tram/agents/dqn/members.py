"""K networks of one architecture as one network with a leading member axis.

`stack` turns K single networks (any module tree whose parameters all live in `Dense` layers:
`CarSetNet`, the QPF `ParticleSetNet`, ...) into one whose Dense weights are (K, in, out) and
biases (K, out); its forward takes (K, .., D) and member k's rows meet only member k's weights
(`tram.agents.dqn.network.affine`, one `baddbmm` per layer). The single network stays the
spec: a group is built from single networks and a member is read back as one, so checkpoints
of a group are ordinary single-network checkpoints.

`build_group(make, seeds)` seeds torch with seeds[k] before building member k, exactly as a
single run with seed k does (`torch.manual_seed(seed)` then the builder), so member k starts
from the single run's initial weights.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence

import torch
from torch import nn

from tram.agents.dqn.network import Dense, members_of


def _dense_layers(net: nn.Module) -> dict[str, Dense]:
    return {name: m for name, m in net.named_modules() if isinstance(m, Dense)}


def _check_only_dense(net: nn.Module) -> None:
    dense = {id(p) for m in _dense_layers(net).values() for p in m.parameters()}
    other = [n for n, p in net.named_parameters() if id(p) not in dense]
    if other or list(net.buffers()):
        raise ValueError(f"cannot stack parameters outside Dense layers: {other or 'buffers'}")


def stack(nets: Sequence[nn.Module]) -> nn.Module:
    """One network with a member axis whose member k equals `nets[k]` (same architecture)."""
    if not nets:
        raise ValueError("stack needs at least one network")
    if members_of(nets[0]) is not None:
        raise ValueError("stack takes single networks, not groups")
    _check_only_dense(nets[0])
    group = copy.deepcopy(nets[0])
    layers = [_dense_layers(n) for n in nets]
    with torch.no_grad():
        for name, layer in _dense_layers(group).items():
            layer.weight = nn.Parameter(torch.stack([m[name].weight for m in layers]).contiguous())
            layer.bias = nn.Parameter(torch.stack([m[name].bias for m in layers]).contiguous())
    return group


def member(group: nn.Module, k: int) -> nn.Module:
    """Member k of a stacked network as a single network (a copy: it shares no storage)."""
    K = members_of(group)
    if K is None:
        raise ValueError("member() takes a network with a member axis")
    if not 0 <= k < K:
        raise IndexError(f"member {k} of a group of {K}")
    single = copy.deepcopy(group)
    with torch.no_grad():
        for layer in _dense_layers(single).values():
            for name in ("weight", "bias"):
                p = getattr(layer, name)
                setattr(layer, name, nn.Parameter(p[k].clone(), requires_grad=p.requires_grad))
    return single


def build_group(make: Callable[[], nn.Module], seeds: Sequence[int]) -> nn.Module:
    """Stack `make()` built under `torch.manual_seed(s)` for each s; the global RNG is untouched."""
    nets = []
    for s in seeds:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(s))
            nets.append(make())
    return stack(nets)
