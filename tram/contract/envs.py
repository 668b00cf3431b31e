"""Environment kinds a scenario may name: each kind owns its contract with the generic layers.

A scenario in experiments.toml is configuration of shared parts: `env` picks the simulator
family (an `EnvKind`) and `params` overrides its defaults. Resolution fills in every default,
so the run key changes whenever any effective parameter does.

An env kind declares everything the runner, the store and the reports need to know about it,
so none of them spells out one paper's names: its outcome labels and which count as success
(`OutcomeSpec`), the extra per-episode values it reports, its observation variants and the
scaler that normalises them, and the parameter overrides it accepts at evaluation time. A new
paper registers its kind with one `register_env_kind(...)` call in a module its plug-in names
in `env_modules` (tram.contract.plugins; imported on first use).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tram.contract import plugins


@dataclass(frozen=True)
class OutcomeSpec:
    """Outcome labels of one env kind: the only place an env's outcome names are spelled.

    `codes` maps the int codes of info["outcome"] to labels (0 means "still running" and is
    never a label); `order` is the display order of tables (default: by code); `success` are the
    labels whose episode time is a success time; `terminal` those that end an episode as a
    terminal state (the rest are truncations, which bootstrap in training).
    """

    codes: Mapping[int, str]
    success: tuple[str, ...]
    terminal: tuple[str, ...]
    order: tuple[str, ...] = ()
    colors: Mapping[str, str] = field(default_factory=dict)  # label -> matplotlib colour

    def __post_init__(self) -> None:
        known = set(self.codes.values())
        if 0 in self.codes:
            raise ValueError("outcome code 0 means 'still running' and takes no label")
        for what in ("success", "terminal", "order", "colors"):
            unknown = set(getattr(self, what)) - known
            if unknown:
                raise ValueError(f"OutcomeSpec.{what} names unknown labels {sorted(unknown)}")
        if self.order and set(self.order) != known:
            raise ValueError("OutcomeSpec.order must list every label once")

    @property
    def labels(self) -> tuple[str, ...]:
        return self.order or tuple(self.codes[c] for c in sorted(self.codes))

    def label(self, codes: Iterable[int]) -> list[str]:
        """Labels of finished episodes' codes; an unknown code is an env bug (ValueError)."""
        out = []
        for c in codes:
            name = self.codes.get(int(c))
            if name is None:
                raise ValueError(
                    f"outcome code {int(c)} is not in the env kind's outcome "
                    f"spec (known: {dict(self.codes)})"
                )
            out.append(name)
        return out

    @property
    def truncations(self) -> tuple[str, ...]:
        """Labels that end an episode without a terminal state (time limits): they bootstrap."""
        return tuple(lab for lab in self.labels if lab not in self.terminal)

    @property
    def truncation_codes(self) -> np.ndarray:
        return np.array([c for c, lab in self.codes.items() if lab not in self.terminal], np.int64)

    def is_success(self, labels: Iterable[str]) -> list[bool]:
        return [lab in self.success for lab in labels]

    @property
    def success_codes(self) -> np.ndarray:
        return np.array([c for c, lab in self.codes.items() if lab in self.success], np.int64)


@dataclass(frozen=True)
class EvalOverride:
    """A parameter override an env kind accepts at evaluation time (e.g. `--ood-speed`).

    `apply(params, value)` returns new resolved params; calling the override checks that the
    value lies in [lo, hi] first (ValueError outside), so every kind reports ranges alike.
    """

    description: str
    lo: float
    hi: float
    apply: Callable[[dict[str, Any], float], dict[str, Any]]
    unit: str = ""

    def __call__(self, params: dict[str, Any], value: float) -> dict[str, Any]:
        value = float(value)
        if not self.lo <= value <= self.hi:
            raise ValueError(
                f"{value:g} is outside the accepted range "
                f"[{self.lo:g}, {self.hi:g}]{' ' + self.unit if self.unit else ''}"
            )
        return self.apply(dict(params), value)


@dataclass(frozen=True)
class FlatLayout:
    """The layout of a "flat" observation (EnvKind.observation_form): a plain vector of `dim`
    features, no car slots. A flat kind's `layout` may return one, or just the int `dim`."""

    dim: int
    names: tuple[str, ...] = ()

    n_cars = 0  # no car slots: what a layer written for car sets reads

    def __post_init__(self) -> None:
        if int(self.dim) < 1 or (self.names and len(self.names) != self.dim):
            raise ValueError(f"FlatLayout needs dim >= 1 and one name per feature, got {self}")


def observation_dim(layout: Any) -> int:
    """The length of one observation of `layout`: an int (a flat kind's layout may be just its
    dimension) or any layout with `dim` (FlatLayout, tram.sim.layout.ObservationLayout)."""
    if isinstance(layout, (int, np.integer)):
        return int(layout)
    dim = getattr(layout, "dim", None)
    if dim is None:
        raise TypeError(f"an observation layout is an int or has `dim`, got {layout!r}")
    return int(dim)


ACTION_KINDS = ("discrete", "box")
OBSERVATION_FORMS = ("car_set", "flat")
TIME_UNITS = ("s", "steps")


@dataclass(frozen=True)
class EnvKind:
    """What the generic layers know of one simulator family; see the module docstring."""

    name: str
    description: str
    resolve: Callable[[dict[str, Any]], dict[str, Any]]  # params -> full params (ValueError)
    make_vec: Callable[[dict[str, Any], int, int, str], Any]  # (params, num_envs, seed, obs)
    layout: Callable[[dict[str, Any], str], Any]  # (params, observation) -> observation layout
    outcomes: OutcomeSpec
    #: observation variant -> description; an agent consumes one of them
    observations: Mapping[str, str]
    #: (params, layout) -> a callable obs -> obs scaled to about [-1, 1]; None: no scaling
    scaler: Callable[[dict[str, Any], Any], Any] | None = None
    #: names of the extra per-episode values the env reports in info["episode_values"]
    episode_values: tuple[str, ...] = ()
    eval_overrides: Mapping[str, EvalOverride] = field(default_factory=dict)
    #: "discrete" (an int per environment) or "box" (a float vector per environment)
    actions: str = "discrete"
    #: how an observation is laid out: "car_set" (ego features then car slots of equal
    #: features, `layout` a tram.sim.layout.ObservationLayout) or "flat" (a plain vector,
    #: `layout` a FlatLayout or just its int dimension; `observation_dim` reads either)
    observation_form: str = "flat"
    #: what episode time counts: "s" of simulated time, or "steps" (decisions) where the env
    #: has no physics clock
    time_unit: str = "s"
    #: the caption of `tram eval`'s table for this kind (what its overrides reproduce)
    eval_caption: str = ""
    #: distributions whose versions every run on this kind records
    packages: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.actions not in ACTION_KINDS:
            raise ValueError(f"EnvKind.actions must be one of {ACTION_KINDS}, got {self.actions!r}")
        if self.observation_form not in OBSERVATION_FORMS:
            raise ValueError(
                f"EnvKind.observation_form must be one of {OBSERVATION_FORMS}, "
                f"got {self.observation_form!r}"
            )
        if self.time_unit not in TIME_UNITS:
            raise ValueError(f"EnvKind.time_unit must be one of {TIME_UNITS}")

    def apply_overrides(
        self, params: dict[str, Any], overrides: Mapping[str, float]
    ) -> dict[str, Any]:
        """Resolved params with evaluation-time overrides applied (ValueError if unknown)."""
        for name, value in overrides.items():
            if name not in self.eval_overrides:
                raise ValueError(
                    f"env kind '{self.name}' accepts no evaluation override "
                    f"{name!r} (valid: {', '.join(self.eval_overrides) or 'none'})"
                )
            params = self.eval_overrides[name](params, value)
        return self.resolve(params)


ENV_KINDS: dict[str, EnvKind] = {}


def register_env_kind(kind: EnvKind) -> EnvKind:
    """Make `kind` available to experiments.toml's `env = "<name>"` (one call per kind)."""
    if kind.name in ENV_KINDS and ENV_KINDS[kind.name] is not kind:
        raise ValueError(f"env kind {kind.name!r} is already registered")
    ENV_KINDS[kind.name] = kind
    return kind


def env_kinds() -> dict[str, EnvKind]:
    """Every env kind the plug-ins register (their env modules are imported on first call)."""
    plugins.load("env")
    return ENV_KINDS


def validate_scenario_params(env: str, params: dict[str, Any]) -> dict[str, Any]:
    return env_kinds()[env].resolve(params)
