"""Helpers for the simulator tests: hand-built states."""

from __future__ import annotations

import pytest

from tram.sim import IntersectionParams
from tram.sim.paper_d.state import SimState


def _make_state(
    prm: IntersectionParams, ego_p: float, ego_v: float, cars, stop_count: int = 0
) -> SimState:
    """One environment; cars = list of dicts with p, v and optional yld, vdes, ab, overtaker."""
    s = SimState.empty(1, prm.n_cars)
    s.ego_p[0], s.ego_v[0], s.stop_count[0] = ego_p, ego_v, stop_count
    s.pend_v[:] = 5.0
    s.pend_vdes[:] = 5.0
    s.pend_ab[:] = 2.0
    s.pend_delay[:] = 1.0
    for j, c in enumerate(cars):
        s.alive[0, j] = True
        s.p[0, j], s.v[0, j] = c["p"], c["v"]
        s.yld[0, j] = c.get("yld", False)
        s.vdes[0, j] = c.get("vdes", max(c["v"], 2.0))
        s.ab[0, j] = c.get("ab", 2.0)
        s.overtaker[0, j] = c.get("overtaker", False)
    for j in range(len(cars), prm.n_cars):
        s.timer[0, j] = 1e9  # empty slot that never respawns
        s.p[0, j], s.vdes[0, j], s.ab[0, j] = 1e3, 5.0, 2.0
    return s


def _backends():
    out = ["numpy"]
    try:
        import numba  # noqa: F401

        out.append("numba")
    except ImportError:
        pass
    return out


BACKENDS = _backends()


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


@pytest.fixture
def make_state():
    """Factory of hand-built one-environment states."""
    return _make_state


@pytest.fixture
def all_backends():
    return list(BACKENDS)


@pytest.fixture
def step_fn(backend):
    """decision_step of the parametrised backend."""
    return _decision_step(backend)


def _decision_step(backend: str):
    if backend == "numba":
        from tram.sim.paper_d.kernel_numba import decision_step_numba

        return decision_step_numba
    from tram.sim.paper_d.dynamics import decision_step

    return decision_step
