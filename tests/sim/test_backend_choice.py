"""Which backend a simulator runs, and that the default one is the numba kernel where installed."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import IntersectionParams, IntersectionSim
from tram.sim.backend import resolve_backend

P = IntersectionParams(n_cars=2)
MISSING = "tram.no_such_kernel_module"


def test_resolve_backend_rules():
    assert resolve_backend("numpy") == "numpy"
    assert resolve_backend("numpy", MISSING) == "numpy"  # never imports the kernel
    assert resolve_backend("auto", MISSING) == "numpy"  # numba is optional
    with pytest.raises(ImportError):
        resolve_backend("numba", MISSING)  # "numba" insists
    with pytest.raises(ValueError, match="backend must be one of .*'auto'.*got 'gpu'"):
        resolve_backend("gpu")


def test_default_backend_is_numba_where_installed():
    pytest.importorskip("numba")
    assert resolve_backend("auto") == "numba" == resolve_backend("numba")
    assert IntersectionSim(P, 1).backend == "numba"
    assert IntersectionSim(P, 1, backend="numpy").backend == "numpy"


def test_sim_rejects_an_empty_batch():
    with pytest.raises(ValueError, match="num_envs must be >= 1"):
        IntersectionSim(P, 0)


def test_sim_defaults_and_layouts():
    prm = IntersectionParams(n_cars=2, n_obs_cars=3)
    sim = IntersectionSim(prm, 2)
    assert sim.seed == 0 and sim.mode == "observed" and sim.num_envs == 2
    assert (sim.layout.n_cars, sim.layout.car_features, sim.layout.dim) == (3, 2, 4 + 3 * 2)
    assert (sim.oracle_layout.n_cars, sim.oracle_layout.car_features) == (3, 4)
    # seed 0 by default: the same episode as an explicit seed 0, another than seed 1
    starts = []
    for seed in (None, 0, 1):
        s = IntersectionSim(prm, 1) if seed is None else IntersectionSim(prm, 1, seed=seed)
        s.reset_slots([0], [4])
        starts.append(s.state.p[0].copy())
    np.testing.assert_array_equal(starts[0], starts[1])
    assert not np.array_equal(starts[0], starts[2])
