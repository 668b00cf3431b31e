"""`plan_eval` narrows the experiment's plan to the request (scenarios) and plans, beside the
OOD jobs, the in-distribution references that an AUROC needs (rpf without the criterion)."""

import math

from tram.config.experiments import load_experiments
from tram.runner.evaluate_plan import EvalRequest, plan_eval
from tram.runner.plan import Job

TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
train_env_steps = 600
[scenarios.a]
env = "paperD"
params = { n_cars = 1 }
[scenarios.b]
env = "paperD"
params = { n_cars = 2 }
[scenarios.c]
env = "paperC"
[agents.go]
kind = "always_take_way"
[agents.rpf]
kind = "rpf"
[experiments.d]
agents = ["go"]
scenarios = ["a", "b"]
seeds = [0, 1]
profile = "tiny"
[experiments.pc]
agents = ["rpf"]
scenarios = ["c"]
seeds = [0]
profile = "tiny"
thresholds = { c_v_safe = [0.2, inf] }
"""


def _file(tmp_path):
    path = tmp_path / "experiments.toml"
    path.write_text(TOML)
    return load_experiments(path)


def test_a_scenario_request_plans_only_that_scenario(tmp_path):
    file = _file(tmp_path)
    both = plan_eval(file, EvalRequest("d", overrides={"ood_speed": (5.0,)}))
    only_b = plan_eval(file, EvalRequest("d", overrides={"ood_speed": (5.0,)}, scenarios=("b",)))
    assert sorted({j.scenario for j in both.jobs}) == ["a", "b"]
    assert {j.scenario for j in only_b.jobs} == {"b"} and len(only_b.jobs) == 2  # 2 seeds
    assert {j.key for j in only_b.jobs} < {j.key for j in both.jobs}


def test_references_are_the_in_distribution_jobs_of_the_scored_evaluations(tmp_path):
    plan = plan_eval(_file(tmp_path), EvalRequest("pc", overrides={"ood_speed": (20.0,)}))
    assert len(plan.references) == 1
    ref = plan.references[0]
    assert isinstance(ref, Job) and ref.kind == "eval" and "eval_overrides" not in ref.config
    assert math.isinf(ref.thresholds["c_v_safe"])  # only rpf without the criterion scores
    ood = [j for j in plan.jobs if math.isinf(j.thresholds["c_v_safe"])]
    assert len(ood) == 1 and ood[0].config["eval_overrides"] == {"ood_speed": 20.0}
    assert ood[0].deps == ref.deps  # the same trained checkpoint
