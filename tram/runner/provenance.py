"""Where a number came from: code version, dirty flag, package versions, host.

The packages recorded are tram's own list (`PACKAGES`), every plug-in's `Plugin.packages`, and
per run the `packages` its agent kind and env kind declare (`run_provenance`).
"""

from __future__ import annotations

import functools
import os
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
    """(commit sha or 'unknown', whether the tree differs from it: uncommitted changes to
    tracked files, or files under tram/ that git does not track nor ignore, such as a new
    plug-in not yet committed)."""
    sha = _git("rev-parse", "HEAD")
    if sha is None:
        return "unknown", False
    status = _git("status", "--porcelain", "--untracked-files=no")
    untracked = _git("ls-files", "--others", "--exclude-standard", "--", "tram")
    return sha, bool(status) or bool(untracked)


def _versions(names) -> dict[str, str]:
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except (metadata.PackageNotFoundError, ValueError):
            continue  # not installed (or not a distribution name): nothing to record
    return versions


@functools.cache
def package_versions() -> dict[str, str]:
    """python, tram's PACKAGES and every plug-in's `Plugin.packages`."""
    from tram.contract import plugins

    return {
        "python": platform.python_version(),
        **_versions(PACKAGES),
        **_versions(plugins.packages()),
    }


def host_name() -> str:
    """The name of the host this coordinator runs on: $TRAM_HOSTNAME, else the system's.

    Read here only. Lease owners ("host:pid:nonce"), runs.host and the rule that releases at
    once the leases of a coordinator on this host whose process is gone all use it: set it
    where machines that share a database also share a host name (containers with one
    hostname), never to one another machine uses; tests set it to simulate two hosts."""
    return os.environ.get("TRAM_HOSTNAME") or socket.gethostname()


def provenance() -> dict:
    sha, dirty = code_version()
    return {
        "code_version": sha,
        "code_dirty": dirty,
        "packages": package_versions(),
        "host": host_name(),
    }


def kind_packages(agent_kind: str | None, env_kind: str | None) -> dict[str, str]:
    """Versions of the distributions an agent kind and an env kind declare (`packages`)."""
    from tram.contract.agents import agent_kinds
    from tram.contract.envs import env_kinds

    agent, env = agent_kinds().get(agent_kind or ""), env_kinds().get(env_kind or "")
    names = (*(agent.packages if agent else ()), *(env.packages if env else ()))
    return _versions(dict.fromkeys(names))


def run_provenance(prov: dict, agent_kind: str | None, env_kind: str | None) -> dict:
    """`prov` (a sweep's `provenance()`) with the packages one run's kinds declare added."""
    extra = kind_packages(agent_kind, env_kind)
    return {**prov, "packages": {**prov["packages"], **extra}} if extra else prov
