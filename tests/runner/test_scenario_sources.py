"""A scenario's train_from (every source-taking training on it starts from those), an
experiment's include, and a profile's experiment_max_seeds: the planning Paper E needs."""

from __future__ import annotations

import pytest

from tram.config.experiments import parse_experiments
from tram.errors import ConfigError
from tram.runner.plan import plan

SRC = [{"agent": "fit", "scenario": "s1"}, {"agent": "fit", "scenario": "s2"}]


def _doc(**over):
    doc = {
        "profiles": {
            "a": {"train_env_steps": 100, "max_seeds": 1, "experiment_max_seeds": {"y": 0}}
        },
        "scenarios": {
            "s1": {"env": "chain", "params": {"slip": 0.1}},
            "s2": {"env": "chain", "params": {"slip": 0.4}},
            "t": {
                "env": "chain",
                "params": {"target": {"setting": "realisable", "sources": [{"slip": 0.1}, {"slip": 0.4}]}},
                "train_from": {"sources": SRC},
            },
        },
        "agents": {
            "fit": {"kind": "model_fit"},
            "m": {"kind": "mlemtrl"},
            "p": {"kind": "psrl"},
        },
        "experiments": {
            "x": {"agents": ["m", "p"], "scenarios": ["t"], "seeds": [0, 1], "profile": "a",
                  "include": ["y"]},
            "y": {"agents": ["m"], "scenarios": ["t"], "seeds": [5, 6], "profile": "a"},
        },
    }  # fmt: skip
    for path, value in over.items():
        *head, last = path.split(".")
        t = doc
        for k in head:
            t = t[k]
        t[last] = value
    return doc


def _plan(tmp_path, experiment="x", **over):
    f = parse_experiments(_doc(**over), tmp_path / "experiments.toml")
    return plan(f, experiment, "a")


def test_a_scenarios_sources_go_to_kinds_that_take_them_and_not_to_psrl(tmp_path):
    jobs = {(j.agent, j.scenario, j.seed): j for j in _plan(tmp_path)}
    m, p = jobs["m", "t", 0], jobs["p", "t", 0]
    fits = [jobs["fit", s, 0].key for s in ("s1", "s2")]
    assert m.config["train_from"] == {"sources": fits}  # in the listed order
    assert [k for _, k in m.deps] == fits
    assert "train_from" not in p.config and not p.deps  # PSRL learns from scratch
    assert all(j.kind == "train" for j in jobs.values())  # online learners: no evaluations


def test_include_adds_the_other_grid_and_experiment_max_seeds_its_seeds(tmp_path):
    jobs = _plan(tmp_path)
    seeds = {(j.agent, j.seed) for j in jobs if j.scenario == "t"}
    # x: max_seeds 1 of [0, 1]; its include y: experiment_max_seeds 0 = all of [5, 6]
    assert seeds == {("m", 0), ("p", 0), ("m", 5), ("m", 6)}
    assert len({j.key for j in jobs}) == len(jobs)
    first_eval = next((i for i, j in enumerate(jobs) if j.kind == "eval"), len(jobs))
    assert all(j.kind == "train" for j in jobs[:first_eval])


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"scenarios.t.train_from": {"sources": [{"agent": "nobody", "scenario": "s1"}]}},
         "names unknown agent 'nobody'"),
        ({"scenarios.t.train_from": {"sources": [{"agent": "fit", "scenario": "s9"}]}},
         "names unknown scenario 's9'"),
        ({"scenarios.t.train_from": {"sources": []}}, "non-empty array of sources"),
        ({"experiments.x.include": ["nope"]}, "include' names 'nope'"),
        ({"experiments.y.include": ["x"]}, "makes a cycle"),
        ({"profiles.a.experiment_max_seeds": {"y": -1}}, "whole number >= 0"),
    ],
)  # fmt: skip
def test_bad_sources_includes_and_seed_limits_are_one_line_errors(tmp_path, over, match):
    with pytest.raises(ConfigError, match=match):
        _plan(tmp_path, **over)


def test_a_cycle_through_scenario_sources_is_refused_when_planned(tmp_path):
    # the transfer learner trains on s1 from t, and t's sources are trained by it on s1
    over = {
        "scenarios.s1.train_from": {"sources": [{"agent": "m", "scenario": "t"}]},
        "scenarios.t.train_from": {"sources": [{"agent": "m", "scenario": "s1"}]},
    }
    with pytest.raises(ConfigError, match="cycle of trainings"):
        _plan(tmp_path, **over)
