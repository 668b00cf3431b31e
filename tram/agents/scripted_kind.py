"""Scripted agent kinds: a policy class with keyword parameters, no training, no checkpoint."""

from __future__ import annotations

import inspect
from collections.abc import Callable

from tram.contract.agents import AgentKind


def _kwargs_resolver(cls_path: str) -> Callable[[dict, dict], tuple[dict, dict]]:
    """Resolve keyword params of a scripted agent against its constructor's defaults."""

    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        cls = _import(cls_path)
        sig = inspect.signature(cls.__init__)
        accepted = {
            n: p.default
            for n, p in sig.parameters.items()
            if n not in ("self", "layout")
            and p.default is not p.empty
            and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
        }
        for key in params:
            if key not in accepted:
                raise ValueError(f"unknown param '{key}' (valid: {', '.join(accepted) or 'none'})")
        if train:
            raise ValueError("scripted agents take no 'train' table")
        return {**accepted, **params}, {}

    return resolve


def _import(path: str):
    module, _, attr = path.rpartition(".")
    return getattr(__import__(module, fromlist=[attr]), attr)


def _scripted_build(cls_path: str):
    def build(
        params: dict,
        layout,
        checkpoint=None,
        thresholds=None,
        *,
        env=None,
        env_params=None,
        episode_seed=None,
    ):
        return _import(cls_path)(layout=layout, **params)

    return build


def scripted_kind(
    name: str,
    cls_path: str,
    description: str,
    env_kinds: tuple[str, ...],
    observation: str = "observed",
) -> AgentKind:
    """A kind whose agent is `cls_path(layout=..., **params)`, trained by nobody: a rule that
    reads the observation of the env kinds it names."""
    return AgentKind(
        name=name,
        description=description,
        trainable=False,
        resolve=_kwargs_resolver(cls_path),
        build=_scripted_build(cls_path),
        observation=lambda params: observation,
        env_kinds=env_kinds,
    )
