"""Which backend a simulator runs: its numba kernel where numba is installed, else numpy."""

from __future__ import annotations

import importlib

BACKENDS = ("auto", "numpy", "numba")


def resolve_backend(backend: str, kernel: str = "tram.sim.paper_d.kernel_numba") -> str:
    """ "numba" when `kernel` imports (numba is optional), else "numpy"; "numba" insists."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    try:
        importlib.import_module(kernel)
    except ImportError:
        if backend == "numba":
            raise
        return "numpy"
    return "numba"
