"""`check_field_types`, the generic type check of the params dataclasses: each annotated type
accepts its values and refuses others with a message naming field, type, value and default."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from tram.sim.paper_d.params import IntersectionParams
from tram.validation import check_field_types


@dataclass
class Sample:
    n: int = 4
    x: float = 0.5
    flag: bool = False
    name: str = "a"
    speeds: tuple[float, ...] = (8.0, 12.0)
    limit: float | None = None
    other: dict = None  # a type the check does not know: anything passes


@pytest.mark.parametrize(
    "field, value",
    [
        ("n", 3),
        ("n", 4.0),  # a float override of a whole number is an integer all the same
        ("n", np.int64(2)),
        ("x", 1),
        ("x", np.float32(0.25)),
        ("flag", True),
        ("flag", np.bool_(False)),
        ("name", "b"),
        ("speeds", [1.0, 2]),
        ("speeds", ()),
        ("limit", None),
        ("limit", 3.5),
        ("other", {"k": 1}),
    ],
)
def test_values_of_the_annotated_type_pass(field, value):
    check_field_types(Sample(**{field: value}))


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("n", "four", "n must be an integer, got 'four' (e.g. n = 4, its default)"),
        ("n", 2.5, "n must be an integer, got 2.5 (e.g. n = 4, its default)"),
        ("n", True, "n must be an integer, got True (e.g. n = 4, its default)"),
        ("x", "half", "x must be a number, got 'half' (e.g. x = 0.5, its default)"),
        ("x", False, "x must be a number, got False"),
        ("flag", 1, "flag must be true or false, got 1 (e.g. flag = false, its default)"),
        ("name", 7, 'name must be a string, got 7 (e.g. name = "a", its default)'),
        (
            "speeds",
            9.0,
            "speeds must be a list of numbers, got 9.0 (e.g. speeds = [8.0, 12.0], its default)",
        ),
        ("speeds", [1.0, "x"], "speeds must be a list of numbers, got [1.0, 'x']"),
        ("limit", "far", "limit must be a number (or absent), got 'far' (or leave it out)"),
    ],
)
def test_other_values_are_refused_naming_field_type_value_and_default(field, value, message):
    with pytest.raises(ValueError) as exc:
        check_field_types(Sample(**{field: value}))
    assert message in str(exc.value)


def test_the_simulator_params_refuse_a_mistyped_field_and_an_unknown_key():
    with pytest.raises(ValueError, match=r"n_cars must be an integer, got 'four'"):
        IntersectionParams(n_cars="four")
    with pytest.raises(ValueError) as exc:
        IntersectionParams.from_dict({"n_car": 4})
    text = str(exc.value)
    assert "unknown IntersectionParams key 'n_car'; valid keys: " in text
    assert "n_cars, " in text  # the valid keys, comma separated
    with pytest.raises(ValueError, match=r"^intention_switch must be in \[0, 1\]$"):
        IntersectionParams(intention_switch=1.5)


def test_types_given_as_classes_not_strings_are_checked_alike():
    import dataclasses

    made = dataclasses.make_dataclass("Made", [("n", int, dataclasses.field(default=4))])
    check_field_types(made(n=2))
    with pytest.raises(ValueError, match=r"^n must be an integer, got 'two' \(e\.g\. n = 4"):
        check_field_types(made(n="two"))
