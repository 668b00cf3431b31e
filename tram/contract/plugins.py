"""Plug-ins: how a paper adds its env kinds, agent kinds, reports and gymnasium ids.

A paper declares itself once, in a `Plugin` bound to the name `PLUGIN` in a module that imports
nothing heavier than this one. tram finds the declarations in three places:
- the modules of the package `tram.plugins` (the built-in papers: one file per paper, found by
  listing the package, so adding a paper edits no shared file);
- the entry-point group `tram.plugins` (a package outside tram declares
  `[project.entry-points."tram.plugins"] mypaper = "mypkg.plugin"`);
- `$TRAM_PLUGINS`, comma-separated module paths (development and tests).

A declaration names, per layer, the modules that register that layer's part when imported:
`env_modules` (`register_env_kind`), `agent_modules` (`register_agent_kind`), `report_modules`
(`register_report`). Each layer's registry imports its modules on first use only, so loading
experiments.toml never imports torch, and a worker preloads only what its jobs use
(`AgentKind.preload`). Gymnasium ids are strings, registered by `import tram` at no cost.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import pkgutil
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from tram.errors import TramError

ENTRY_POINT_GROUP = "tram.plugins"
ENV_VAR = "TRAM_PLUGINS"
LAYERS = ("env", "agent", "report")
#: Each plug-in owns a block of this many counter-RNG stream tags (tram.sim.rng: 8-bit tags).
RNG_BLOCK_SIZE = 16
RNG_BLOCKS = 256 // RNG_BLOCK_SIZE


@dataclass(frozen=True)
class GymId:
    """One gymnasium id: single-env and native-batch entry points ("module:Class")."""

    id: str
    entry_point: str
    vector_entry_point: str | None = None
    kwargs: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Plugin:
    """One paper (or shared family) as tram's layers see it; see the module docstring."""

    name: str
    description: str = ""
    env_modules: tuple[str, ...] = ()
    agent_modules: tuple[str, ...] = ()
    report_modules: tuple[str, ...] = ()
    gym_ids: tuple[GymId, ...] = ()
    #: counter-RNG tag blocks it owns (tags block * 16 ... block * 16 + 15), checked unique
    #: across plug-ins: `rng_tags` hands out tags of a block by name
    rng_blocks: tuple[int, ...] = ()
    #: distributions whose versions every run records (numpy and torch always are)
    packages: tuple[str, ...] = ()

    def modules(self, layer: str) -> tuple[str, ...]:
        return getattr(self, f"{layer}_modules")


_PLUGINS: dict[str, Plugin] | None = None
_LOADED: set[str] = set()


def _declaration(module_path: str, origin: str) -> Plugin:
    try:
        module = importlib.import_module(module_path)
    except ImportError as exc:
        raise TramError(
            f"plug-in module {module_path!r} ({origin}) cannot be imported: {exc}",
            "install it, or remove it from $TRAM_PLUGINS / its package's entry points",
        ) from None
    plugin = getattr(module, "PLUGIN", None)
    if not isinstance(plugin, Plugin):
        raise TramError(
            f"plug-in module {module_path!r} ({origin}) defines no PLUGIN = Plugin(...)",
            "declare the paper's modules in a Plugin bound to PLUGIN",
        )
    return plugin


def _discover() -> list[tuple[str, str]]:
    """(module path, where it was found) of every declaration, built-ins first."""
    builtin = importlib.import_module("tram.plugins")  # by name: it imports this module

    found = [
        (f"{builtin.__name__}.{m.name}", "built in")
        for m in sorted(pkgutil.iter_modules(builtin.__path__), key=lambda m: m.name)
        if not m.name.startswith("_")
    ]
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.append((ep.value.split(":")[0], f"entry point {ep.name!r}"))
    for path in filter(None, (p.strip() for p in os.environ.get(ENV_VAR, "").split(","))):
        found.append((path, f"${ENV_VAR}"))
    return list(dict.fromkeys(found))


def plugins() -> dict[str, Plugin]:
    """Every declared plug-in by name (discovered once per process)."""
    global _PLUGINS
    if _PLUGINS is None:
        found: dict[str, Plugin] = {}
        for path, origin in _discover():
            p = _declaration(path, origin)
            if p.name in found and found[p.name] != p:
                raise TramError(f"two plug-ins are named {p.name!r}", "rename one of them")
            found[p.name] = p
        _check_rng_blocks(found.values())
        _PLUGINS = found
    return _PLUGINS


def load(layer: str) -> None:
    """Import every plug-in's modules of `layer` ("env", "agent", "report"), once."""
    if layer not in LAYERS:
        raise ValueError(f"layer must be one of {LAYERS}, got {layer!r}")
    if layer in _LOADED:
        return
    _LOADED.add(layer)  # first: a module that asks its own registry does not recurse
    for plugin in plugins().values():
        for module in plugin.modules(layer):
            importlib.import_module(module)


def reset() -> None:
    """Forget what was discovered (tests that change $TRAM_PLUGINS)."""
    global _PLUGINS
    _PLUGINS = None
    _LOADED.clear()


def _check_rng_blocks(found) -> None:
    owner: dict[int, str] = {}
    for p in found:
        for b in p.rng_blocks:
            if not 0 <= b < RNG_BLOCKS:
                raise TramError(
                    f"plug-in {p.name!r} claims counter-RNG block {b}",
                    f"blocks are 0 to {RNG_BLOCKS - 1}",
                )
            if b in owner and owner[b] != p.name:
                raise TramError(
                    f"plug-ins {owner[b]!r} and {p.name!r} both claim counter-RNG block {b}",
                    "give one of them a block no other plug-in claims (Plugin.rng_blocks)",
                )
            owner[b] = p.name


def rng_tags(plugin: str, block: int, names: tuple[str, ...], first: int = 0) -> dict[str, int]:
    """Counter-RNG stream tags of one of `plugin`'s blocks, by name: block * 16 + first + i.

    Tags are never picked by hand: a plug-in claims blocks in its declaration (checked unique
    at discovery) and names the streams of each, so two papers' draws never share a stream.
    """
    declared = plugins().get(plugin)
    if declared is None or block not in declared.rng_blocks:
        raise ValueError(f"plug-in {plugin!r} does not claim counter-RNG block {block}")
    if first + len(names) > RNG_BLOCK_SIZE:
        raise ValueError(f"a block holds {RNG_BLOCK_SIZE} tags; {first + len(names)} asked for")
    return {n: block * RNG_BLOCK_SIZE + first + i for i, n in enumerate(names)}


def gym_ids() -> list[GymId]:
    return [g for p in plugins().values() for g in p.gym_ids]


def packages() -> tuple[str, ...]:
    """Distributions whose versions runs record, as the plug-ins declare them."""
    return tuple(dict.fromkeys(pkg for p in plugins().values() for pkg in p.packages))
