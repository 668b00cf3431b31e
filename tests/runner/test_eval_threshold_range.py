"""`tram eval --threshold` / `--cv-safe` values are held to the range the agent kind declares
for the axis, as experiments.toml's thresholds are: nothing impossible is planned."""

import math

import pytest

from tram.config.experiments import load_experiments
from tram.errors import TramError
from tram.runner.evaluate_plan import EvalRequest, plan_eval

TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
train_env_steps = 600
[scenarios.s]
env = "paperD"
params = { n_cars = 2 }
[agents.oracle]
kind = "dqn"
params = { observation = "oracle" }
[agents.ie]
kind = "qmdp_ie"
weights_from = "oracle"
[experiments.t]
agents = ["oracle", "ie"]
scenarios = ["s"]
seeds = [0]
profile = "tiny"
thresholds = { zeta_threshold = [0.5] }
"""


@pytest.fixture
def file(tmp_path):
    path = tmp_path / "experiments.toml"
    path.write_text(TOML)
    return load_experiments(path)


@pytest.mark.parametrize("value", [1.5, -0.1, math.nan])
def test_a_zeta_threshold_outside_0_1_is_refused_with_the_range(file, value):
    with pytest.raises(TramError) as exc:
        plan_eval(file, EvalRequest("t", thresholds={"zeta_threshold": (0.9, value)}))
    line = exc.value.line()
    assert "zeta_threshold" in line and "outside [0, 1]" in line and "'ie'" in line


@pytest.mark.parametrize("value", [0.0, 0.99, 1.0])
def test_values_in_the_range_and_at_its_ends_are_planned(file, value):
    plan = plan_eval(file, EvalRequest("t", thresholds={"zeta_threshold": (value,)}))
    ie = [j for j in plan.jobs if j.agent == "ie"]
    assert [j.thresholds["zeta_threshold"] for j in ie] == [value]
