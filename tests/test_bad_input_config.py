"""Values a new user's experiments.toml or command line may hold that used to pass silently, or
fail far from their cause: each is refused when loaded, naming the value and the fix."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from tests.conftest import ROOT
from tram.cli import app
from tram.config import load_experiments
from tram.errors import ConfigError
from tram.sim.paper_c.params import PaperCParams
from tram.sim.paper_d.params import IntersectionParams

SOURCE = (ROOT / "experiments.toml").read_text()
SMOKE_THRESHOLDS = "thresholds = { zeta_threshold = [0.5, 0.9] }"


def _load(tmp_path, old: str, new: str):
    assert old in SOURCE
    path = tmp_path / "experiments.toml"
    path.write_text(SOURCE.replace(old, new, 1))
    return load_experiments(path)


@pytest.mark.parametrize("bad", ["1.5", "-0.1", "nan"])
def test_a_threshold_outside_its_axis_range_is_refused(tmp_path, bad):
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, SMOKE_THRESHOLDS, f"thresholds = {{ zeta_threshold = [0.5, {bad}] }}")
    assert "'experiments.smoke.thresholds.zeta_threshold' value" in err.value.problem
    assert "outside [0, 1], the range agent kind 'qmdp_ie' accepts" in err.value.problem
    assert err.value.fix == "write values from 0 to 1"


def test_the_range_ends_are_accepted(tmp_path):
    file = _load(tmp_path, SMOKE_THRESHOLDS, "thresholds = { zeta_threshold = [0, 1] }")
    assert file.experiments["smoke"].thresholds == {"zeta_threshold": [0.0, 1.0]}


def test_a_repeated_seed_is_refused(tmp_path):
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, 'seeds = [0, 1]\nprofile = "smoke"', 'seeds = [0, 0]\nprofile = "smoke"')
    assert err.value.problem.endswith("'experiments.smoke.seeds' repeats 0")
    assert err.value.fix == "list each seed once"


def test_a_scenario_parameter_of_the_wrong_type_names_field_type_and_default(tmp_path):
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, "params = { n_cars = 4 }", 'params = { n_cars = "four" }')
    assert err.value.line().endswith(
        "'scenarios.paperD-4cars.params': n_cars must be an integer, got 'four' "
        "(e.g. n_cars = 4, its default)"
    )


@pytest.mark.parametrize(
    ("cls", "params", "message"),
    [
        (IntersectionParams, {"n_cars": "four"}, "n_cars must be an integer, got 'four'"),
        (IntersectionParams, {"n_cars": 2.5}, "n_cars must be an integer, got 2.5"),
        (IntersectionParams, {"p_yield": True}, "p_yield must be a number, got True"),
        (IntersectionParams, {"overtake": 1}, "overtake must be true or false, got 1"),
        (IntersectionParams, {"deadlock_rule": 3}, "deadlock_rule must be a string, got 3"),
        (PaperCParams, {"substep_pattern": [6, "a"]}, "substep_pattern must be a list of integers"),
        (PaperCParams, {"ood_speed": "fast"}, "ood_speed must be a number (or absent)"),
    ],
)
def test_params_dataclasses_check_every_field_type(cls, params, message):
    with pytest.raises(ValueError) as err:
        cls.from_dict(params)
    assert str(err.value).startswith(message)


def test_values_of_the_right_type_pass():
    assert IntersectionParams.from_dict({"n_cars": 2, "p_yield": 1}).p_yield == 1
    assert IntersectionParams.from_dict({"n_cars": 2.0}).n_cars == 2  # a float override
    assert PaperCParams.from_dict({"ood_speed": None, "substep_pattern": (5, 5)}).ood_speed is None


@pytest.mark.parametrize("command", [["sweep", "smoke", "--dry-run"], ["eval", "-x", "smoke"]])
def test_a_negative_worker_count_is_refused(tmp_path, command):
    out = CliRunner().invoke(app, [*command, "-w", "-3", "--db", f"sqlite:///{tmp_path / 't.db'}"])
    assert out.exit_code == 2
    assert "--workers" in out.output
    assert not (tmp_path / "t.db").exists()
