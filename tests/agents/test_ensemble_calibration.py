"""`c_v_safe = "auto"` without training: the percentile rule on a hand-built c_v sample, the
canonical thresholds (hence run keys) it plans, and the refusals of bad words."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tram.agents.ensemble import calibration as C
from tram.config.experiments import load_experiments
from tram.errors import ConfigError, TramError
from tram.runner.evaluate_plan import EvalRequest, parse_thresholds, plan_eval
from tram.runner.plan import plan


def test_threshold_is_the_percentile_of_the_sample_by_hand():
    cv = np.arange(1, 101) / 100.0  # 0.01 .. 1.00, shuffled below
    rng = np.random.default_rng(0)
    # p99, linear interpolation: rank 0.99 * 99 = 98.01 -> 0.99 + 0.01 * (1.00 - 0.99)
    assert C.threshold_from_sample(rng.permutation(cv), 99) == pytest.approx(0.9901)
    # p50 of 0.01..1.00: halfway between 0.50 and 0.51
    assert C.threshold_from_sample(cv, 50) == pytest.approx(0.505)
    # non-finite c_v (none in practice) are left out, not counted as huge
    assert C.threshold_from_sample(np.r_[cv, np.inf, np.nan], 99) == pytest.approx(0.9901)
    with pytest.raises(ValueError, match="no finite"):
        C.threshold_from_sample(np.array([np.nan]), 99)


def test_auto_words_and_their_canonical_thresholds():
    assert C.parse_auto("auto") == 99.0 and C.parse_auto(" AUTO:95 ") == 95.0
    assert C.parse_auto(0.2) is None and C.parse_auto(math.inf) is None
    for bad in ("autox", "auto:", "auto:abc", "auto:0", "auto:101", "p99"):
        with pytest.raises(ValueError):
            C.parse_auto(bad)
    planned = C.plan_thresholds({"c_v_safe": "auto", "cv_mean_floor": 0.01}, 500)
    assert planned == {
        "cv_mean_floor": 0.01,
        "c_v_safe_auto": 99.0,
        "c_v_safe_auto_episodes": 500.0,
    }
    assert C.plan_thresholds({"c_v_safe": "auto:99"}, 500) == C.plan_thresholds(
        {"c_v_safe": "auto"}, 500
    )
    assert C.plan_thresholds({"c_v_safe": 0.2}, 500) == {"c_v_safe": 0.2}  # numbers unchanged
    with pytest.raises(ValueError, match="only c_v_safe"):
        C.plan_thresholds({"cv_mean_floor": "auto"}, 500)


TOML = """
[profiles.tiny]
eval_episodes = 16
eval_batch = 16
train_env_steps = 480
[scenarios.paperC]
env = "paperC"
[agents.rpf]
kind = "rpf"
[experiments.paperC]
agents = ["rpf"]
scenarios = ["paperC"]
seeds = [0, 1]
profile = "tiny"
thresholds = { c_v_safe = [0.2, inf, THRESHOLD] }
"""


def _file(tmp_path, word: str):
    p = tmp_path / "experiments.toml"
    p.write_text(TOML.replace("THRESHOLD", word))
    return load_experiments(p)


def test_experiments_toml_accepts_auto_and_keys_hold_percentile_and_episodes(tmp_path):
    with_auto = plan(_file(tmp_path, '"auto"'), "paperC")
    numbers = plan(_file(tmp_path, "0.3"), "paperC")
    evals = [j for j in with_auto if j.kind == "eval"]
    auto = [j for j in evals if "c_v_safe_auto" in j.thresholds]
    assert len(auto) == 2  # one per seed
    for j in auto:
        assert j.config["thresholds"] == {"c_v_safe_auto": 99.0, "c_v_safe_auto_episodes": 16.0}
        assert j.thresholds == j.config["thresholds"]
    # the numeric thresholds' keys do not change when auto joins the axis
    keys = lambda jobs: {j.key for j in jobs if "c_v_safe" in j.thresholds}  # noqa: E731
    fixed = {j.key for j in numbers if j.thresholds.get("c_v_safe") in (0.2, math.inf)}
    assert fixed <= keys(evals)
    assert plan(_file(tmp_path, '"auto:99"'), "paperC") == with_auto  # same canonical form
    other = {j.key for j in plan(_file(tmp_path, '"auto:95"'), "paperC")}
    assert {j.key for j in auto}.isdisjoint(other)  # the percentile is in the key


def test_bad_words_are_refused_with_problem_and_fix(tmp_path):
    with pytest.raises(ConfigError, match="auto"):
        _file(tmp_path, '"automatic"')
    file = _file(tmp_path, "0.3")
    assert parse_thresholds("0.2,inf,auto,auto:95") == (0.2, math.inf, "auto", "auto:95")
    with pytest.raises(TramError, match="percentile"):
        plan_eval(file, EvalRequest("paperC", thresholds={"c_v_safe": ("auto:200",)}))
    ev = plan_eval(file, EvalRequest("paperC", thresholds={"c_v_safe": ("auto",)}, episodes=40))
    assert {j.config["thresholds"]["c_v_safe_auto_episodes"] for j in ev.jobs} == {40.0}


def test_in_distribution_params_drop_the_ood_speed():
    from tram.sim.paper_c.kind import PAPER_C

    base = PAPER_C.resolve({})
    ood = PAPER_C.apply_overrides(base, {"ood_speed": 20.0})
    assert ood["ood_speed"] == 20.0
    assert C.in_distribution(PAPER_C, ood) == base
    assert C.in_distribution(PAPER_C, base) == base
