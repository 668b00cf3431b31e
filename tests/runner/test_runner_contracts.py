"""Small runner rules by hand: value lists of `tram eval` options, outcome-spec validation, env
kind overrides, and a worker's results and errors (problem and fix of each TramError)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from tram.contract.envs import EnvKind, EvalOverride, OutcomeSpec, env_kinds
from tram.errors import TramError
from tram.runner import jobs
from tram.runner.evaluate_plan import MAX_VALUES, parse_assignment, parse_thresholds, parse_values

CODES = {1: "goal", 2: "crash", 3: "timeout"}


def test_value_lists_ranges_and_their_limits():
    assert parse_values("20") == (20.0,)
    assert parse_values("10,15,10") == (10.0, 15.0)  # each once, in order
    assert parse_values("10:11:0.25") == (10.0, 10.25, 10.5, 10.75, 11.0)
    assert parse_values("10:11:0.1")[3] == 10.3  # rounded: values enter run keys
    assert parse_values("1:3") == (1.0, 2.0, 3.0)
    assert len(parse_values(f"1:{MAX_VALUES}")) == MAX_VALUES  # exactly the limit is fine
    with pytest.raises(TramError) as err:
        parse_values(f"1:{MAX_VALUES + 1}", "--ood-speed")
    assert (
        err.value.problem == f"--ood-speed: range '1:{MAX_VALUES + 1}' has {MAX_VALUES + 1} values"
    )
    assert err.value.fix == f"use a larger step (at most {MAX_VALUES} values)"
    many = ",".join(str(i) for i in range(MAX_VALUES + 1))
    with pytest.raises(TramError) as err:
        parse_values(many, "--x")
    assert (err.value.problem, err.value.fix) == (
        f"--x: {MAX_VALUES + 1} values",
        f"at most {MAX_VALUES}",
    )


@pytest.mark.parametrize("inf, tail", [(False, ""), (True, ", or inf")])
def test_a_non_number_names_the_forms_that_are(inf, tail):
    with pytest.raises(TramError) as err:
        parse_values("fast", "--threshold", inf=inf)
    assert err.value.problem == "--threshold: 'fast' is not a number"
    assert err.value.fix == (
        "write a value (20), a list (10,15,20) or a range lo:hi[:step] (10:20:2)" + tail
    )
    assert parse_values("inf", inf=True) == (float("inf"),)


def test_outcome_spec_refuses_unknown_labels_in_every_field():
    OutcomeSpec(CODES, success=("goal",), terminal=("goal", "crash"), colors={"goal": "g"})
    for field, value in (
        ("success", ("win",)),
        ("terminal", ("win",)),
        ("order", ("win",)),
        ("colors", {"win": "g"}),
    ):
        kw = {"success": (), "terminal": (), field: value}
        with pytest.raises(
            ValueError, match=rf"^OutcomeSpec.{field} names unknown labels \['win'\]$"
        ):
            OutcomeSpec(CODES, **kw)
    with pytest.raises(ValueError, match="^OutcomeSpec.order must list every label once$"):
        OutcomeSpec(CODES, (), (), order=("goal", "crash"))
    with pytest.raises(ValueError, match="^outcome code 0 means 'still running'"):
        OutcomeSpec({0: "none", 1: "goal"}, (), ())
    spec = OutcomeSpec(CODES, ("goal",), ("goal",), order=("crash", "goal", "timeout"))
    assert spec.labels == ("crash", "goal", "timeout")
    assert OutcomeSpec(CODES, (), ()).labels == ("goal", "crash", "timeout")
    assert spec.label([2, 1]) == ["crash", "goal"] and spec.is_success(["goal", "crash"]) == [
        True,
        False,
    ]
    with pytest.raises(ValueError, match="outcome code 9 is not in the env kind's outcome spec"):
        spec.label([9])
    assert spec.success_codes.tolist() == [1]


def test_overrides_are_checked_and_named():
    kind = EnvKind(
        name="toy",
        description="",
        resolve=dict,
        make_vec=None,
        layout=None,
        outcomes=OutcomeSpec(CODES, (), ()),
        observations={},
        eval_overrides={
            "speed": EvalOverride("s", 1.0, 5.0, lambda p, v: {**p, "v": v}, "m/s"),
            "gap": EvalOverride("g", 0.0, 1.0, lambda p, v: {**p, "g": v}),
        },
    )
    assert kind.apply_overrides({"a": 1}, {"speed": 2.0, "gap": 0.5}) == {
        "a": 1,
        "v": 2.0,
        "g": 0.5,
    }
    with pytest.raises(
        ValueError,
        match=r"^env kind 'toy' accepts no evaluation override 'x' \(valid: speed, gap\)$",
    ):
        kind.apply_overrides({}, {"x": 1.0})
    with pytest.raises(ValueError, match=r"^7 is outside the accepted range \[1, 5\] m/s$"):
        kind.apply_overrides({}, {"speed": 7.0})
    bare = EnvKind(
        name="b",
        description="",
        resolve=dict,
        make_vec=None,
        layout=None,
        outcomes=OutcomeSpec(CODES, (), ()),
        observations={},
    )
    with pytest.raises(ValueError, match=r"\(valid: none\)$"):
        bare.apply_overrides({}, {"x": 1.0})


def _eval_config(episodes=3, weights=None):
    params = env_kinds()["paperD"].resolve({"n_cars": 1})
    return {
        "job": "eval",
        "agent": {"name": "y", "kind": "always_yield", "params": {}, "train": {}},
        "env": {"kind": "paperD", "params": params},
        "seed": 0,
        "episode_seed": 11,
        "episodes": episodes,
        "thresholds": {},
        "weights": weights,
    }


def test_an_eval_job_returns_its_episodes_and_summary():
    out = jobs.run_eval(_eval_config(), None, eval_batch=2)
    assert out["summary"]["episodes"] == 3 and sum(out["summary"]["outcomes"].values()) == 3
    assert out["episodes"]["seed"] == 11 and sorted(out["episodes"]["index"]) == [0, 1, 2]
    assert out["summary"]["env_steps"] > 0 and out["wall_time_s"] >= 0


def test_an_eval_job_whose_checkpoint_is_gone_says_how_to_recover(tmp_path):
    with pytest.raises(TramError) as err:
        jobs.run_eval(_eval_config(weights="a" * 64), str(tmp_path / "gone.pt"), eval_batch=2)
    assert err.value.problem == f"checkpoint of run {'a' * 12} is missing ({tmp_path / 'gone.pt'})"
    assert err.value.fix == (
        "rerun the sweep with --retry-failed after restoring results/checkpoints, "
        "or delete that train run"
    )


def test_value_parsing_refusals_name_the_option_and_the_fix():
    with pytest.raises(TramError) as err:
        parse_values("1:2:3:4", "--ood-speed")
    assert (err.value.problem, err.value.fix) == (
        "--ood-speed: range '1:2:3:4' must be lo:hi or lo:hi:step",
        "e.g. 10:20:2 for 10, 12, ..., 20",
    )
    with pytest.raises(TramError) as err:
        parse_values("x:2", "--ood-speed")  # the low end of a range
    assert err.value.problem == "--ood-speed: 'x' is not a number"
    with pytest.raises(TramError) as err:
        parse_assignment("zeta", "--threshold")
    assert (err.value.problem, err.value.fix) == (
        "--threshold: 'zeta' is not NAME=VALUES",
        "e.g. --threshold zeta_threshold=0.5,0.9",
    )
    assert parse_assignment(" zeta = 0.5,0.9", "--threshold") == ("zeta", (0.5, 0.9))


def test_range_values_are_rounded_to_nine_decimals():
    assert parse_values("1.0000000004:2") == (1.0, 2.0)


def test_thresholds_are_numbers_inf_or_words_each_once():
    inf = float("inf")
    assert parse_thresholds("0.2,inf,Auto,auto:90,0.2,auto") == (0.2, inf, "auto", "auto:90")
    assert parse_thresholds("0:1:0.5,+inf") == (0.0, 0.5, 1.0, inf)
    with pytest.raises(TramError) as err:
        parse_thresholds("1:x")
    assert err.value.problem == "value: 'x' is not a number"  # the default option name


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_git_returns_the_commands_output_and_none_on_failure():
    from tram.runner.provenance import _git

    assert _git("--version").startswith("git version ")  # runs outside any repository too
    assert _git("no-such-git-command") is None


def test_provenance_names_the_host_and_package_versions():
    import platform
    import socket

    from tram.runner.provenance import provenance

    p = provenance()
    assert p["host"] == socket.gethostname()
    assert p["packages"]["python"] == platform.python_version()
    assert p["packages"]["numpy"] == np.__version__
    assert isinstance(p["code_dirty"], bool) and p["code_version"]


def test_an_eval_job_hands_its_thresholds_to_the_agent_and_reports_progress(monkeypatch):
    import dataclasses

    from tram.contract import agents as registry

    kind = registry.AGENT_KINDS["always_yield"]
    seen = []

    def build(params, layout, checkpoint=None, thresholds=None, **kw):
        seen.append(thresholds)
        return kind.build(params, layout, checkpoint, thresholds, **kw)

    monkeypatch.setitem(
        registry.AGENT_KINDS, "always_yield", dataclasses.replace(kind, build=build)
    )
    config = {**_eval_config(episodes=4), "thresholds": {"zeta_threshold": 0.7}}
    done = []
    jobs.run_eval(config, None, eval_batch=2, on_progress=done.append)
    assert seen == [{"zeta_threshold": 0.7}]
    assert sum(done) == 4 and all(n > 0 for n in done)  # finished episodes, as they finish
    del config["thresholds"]
    jobs.run_eval(config, None, eval_batch=2)
    assert seen[-1] == {}  # a config without thresholds gives the agent an empty table
