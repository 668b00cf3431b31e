"""Generic checks of the frozen parameter dataclasses, by their annotated field types.

Low level on purpose (numpy only): the simulators' params (`tram.sim`), the particle filter's
and the agents' training tables (`tram.agents`) all use it, so `n_cars = "four"` or
`learning_rate = "fast"` is refused where the table is read, naming the field, the type, the
value and the default, never later as an unrelated comparison or a TypeError in training.
Annotations may be strings (`from __future__ import annotations`) or classes; both are read.
"""

from __future__ import annotations

import dataclasses
import json
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

_TYPE_WORDS = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string"}


def _fits(value: Any, t: str, exact_ints: bool = False) -> bool:
    """Whether `value` is of annotated type `t`; `exact_ints` refuses 4.0 for an int field."""
    if t.endswith(" | None"):
        return value is None or _fits(value, t.removesuffix(" | None"), exact_ints)
    if t.startswith("tuple[") and t.endswith(", ...]"):
        inner = t[len("tuple[") : -len(", ...]")]
        return isinstance(value, (list, tuple)) and all(_fits(v, inner, exact_ints) for v in value)
    if t == "bool":
        return isinstance(value, (bool, np.bool_))
    if isinstance(value, (bool, np.bool_)):
        return False  # true is no number
    if t == "int":  # 4.0 from a float override is an integer all the same (unless exact_ints)
        return isinstance(value, numbers.Integral) or (
            not exact_ints and isinstance(value, numbers.Real) and float(value).is_integer()
        )
    if t == "float":
        return isinstance(value, numbers.Real)
    if t == "str":
        return isinstance(value, str)
    return True  # a type this check does not know: the dataclass's own checks decide


def _type_word(t: str) -> str:
    if t.endswith(" | None"):
        return _type_word(t.removesuffix(" | None")) + " (or absent)"
    if t.startswith("tuple[") and t.endswith(", ...]"):
        return f"a list of {_type_word(t[len('tuple[') : -len(', ...]')]).split(' ', 1)[1]}s"
    return _TYPE_WORDS.get(t, t)


def _type_of(f: dataclasses.Field) -> str:
    return f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))


def example(name: str, default: Any) -> str:
    """The fix of a refused value: its default as TOML writes it, or "or leave it out"."""
    if isinstance(default, tuple):
        default = list(default)
    if default is None:
        return "or leave it out"
    return f"e.g. {name} = {json.dumps(default)}, its default"


def check_types(
    cls: Any,
    values: Mapping[str, Any],
    *,
    defaults: Mapping[str, Any] | None = None,
    exact_ints: bool = False,
) -> None:
    """Every value of `values` named like a field of dataclass `cls` is of that field's
    annotated type, else ValueError naming the field, the type, the value and the default
    (`defaults[name]` where given: a table whose defaults are not the dataclass's, as rpf's).
    Names that are no field are left to the caller (its unknown-key check)."""
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        value, t = values[f.name], _type_of(f)
        if not _fits(value, t, exact_ints):
            if defaults is not None and f.name in defaults:
                default = defaults[f.name]
            else:
                default = f.default if f.default is not dataclasses.MISSING else None
            raise ValueError(
                f"{f.name} must be {_type_word(t)}, got {value!r} ({example(f.name, default)})"
            )


def check_field_types(params: Any, *, exact_ints: bool = False) -> None:
    """Every field of a params dataclass holds a value of its annotated type, else ValueError
    naming the field, the type, the value and the default: done once, generically, from the
    field types (`n_cars = "four"` would otherwise fail later as an unrelated comparison).
    `exact_ints`: an int field refuses a float even if whole (a training table's sizes)."""
    values = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    check_types(type(params), values, exact_ints=exact_ints)
