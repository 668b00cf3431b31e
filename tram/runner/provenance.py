"""Where a number came from: code version, dirty flag, package versions, host."""

from __future__ import annotations

import functools
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGES = ("tram", "numpy", "scipy", "torch", "gymnasium", "sqlalchemy", "pandas", "numba")


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.cache
def code_version() -> tuple[str, bool]:
    """(commit sha or 'unknown', whether the tracked tree has uncommitted changes)."""
    sha = _git("rev-parse", "HEAD")
    if sha is None:
        return "unknown", False
    status = _git("status", "--porcelain", "--untracked-files=no")
    return sha, bool(status)


@functools.cache
def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return versions


def provenance() -> dict:
    sha, dirty = code_version()
    return {
        "code_version": sha,
        "code_dirty": dirty,
        "packages": package_versions(),
        "host": socket.gethostname(),
    }
