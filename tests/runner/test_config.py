"""experiments.toml validation: one-line errors naming file, key and the valid choices."""

import dataclasses
import re
from pathlib import Path

import pytest

from tram.config import load_experiments
from tram.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]

BASE = """
[profiles.smoke]
eval_episodes = 4
[scenarios.s]
env = "paperD"
params = { n_cars = 2 }
[agents.a]
kind = "always_yield"
[experiments.e]
agents = ["a"]
scenarios = ["s"]
seeds = [0]
profile = "smoke"
"""


def write(tmp_path, text):
    p = tmp_path / "experiments.toml"
    p.write_text(text)
    return p


def test_repository_file_is_valid():
    f = load_experiments(ROOT / "experiments.toml")
    assert {"smoke", "paperD"} <= set(f.experiments)
    assert {"smoke", "quick", "paper"} <= set(f.profiles)


def test_minimal_file_loads(tmp_path):
    f = load_experiments(write(tmp_path, BASE))
    assert f.experiments["e"].agents == ["a"]
    assert f.scenarios["s"].params == {"n_cars": 2}


@pytest.mark.parametrize(
    "edit, expect",
    [
        (("[agents.a]", "[agents.a]\ncolour = 1"), ["agents.a.colour", "valid keys"]),
        (
            ("eval_episodes = 4", 'eval_episodes = "four"'),
            ["profiles.smoke.eval_episodes", "integer"],
        ),
        (('agents = ["a"]', 'agents = ["nobody"]'), ["experiments.e.agents", "nobody", "valid: a"]),
        (('scenarios = ["s"]', 'scenarios = ["nowhere"]'), ["nowhere", "valid: s"]),
        (
            ('kind = "always_yield"', 'kind = "teleport"'),
            ["agents.a.kind", "teleport", "always_yield"],
        ),
        (("n_cars = 2", "n_cars = 2, warp = 3"), ["scenarios.s.params", "warp"]),
        (('profile = "smoke"', 'profile = "huge"'), ["huge", "valid: smoke"]),
        (("seeds = [0]", "seeds = [-1]"), ["experiments.e.seeds"]),
        (("[profiles.smoke]", "[profile.smoke]"), ["top-level", "profile"]),
        (
            ("seeds = [0]", "seeds = [0]\nthresholds = { zeta_threshold = [0.5] }"),
            ["thresholds.zeta_threshold", "none of the experiment's agents"],
        ),
    ],
)
def test_bad_input_names_the_problem(tmp_path, edit, expect):
    old, new = edit
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_experiments(path)
    line = info.value.line()
    assert "\n" not in line
    assert str(path) in line
    for word in expect:
        assert word in line


def test_toml_syntax_error_is_one_line(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_experiments(write(tmp_path, BASE + "\n[agents.b\n"))
    assert "not valid TOML" in info.value.line()


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_experiments(tmp_path / "nope.toml")


# --- pairings: agent kinds declare the env kinds they support; weights_from where it belongs ---

WEIGHTS = (
    BASE
    + """
[agents.o]
kind = "dqn"
params = { observation = "oracle" }
[agents.q]
kind = "qmdp"
weights_from = "o"
"""
)


@pytest.mark.parametrize(
    "edit, expect",
    [
        (
            ('kind = "always_yield"', 'kind = "always_yield"\nweights_from = "o"'),
            ["agents.a.weights_from", "'always_yield' takes no weights", "qmdp"],
        ),
        (('weights_from = "o"', ""), ["agent 'q' of kind 'qmdp' needs", "weights_from"]),
        (
            ('weights_from = "o"', 'weights_from = "a"'),
            ["agents.q.weights_from", "'always_yield', which trains no weights"],
        ),
        (
            ('observation = "oracle"', 'observation = "lidar"'),
            ["agent 'o' observes 'lidar'", "'paperD'", "valid: observed, oracle"],
        ),
    ],
)
def test_bad_pairings_fail_at_load(tmp_path, edit, expect):
    old, new = edit
    text = WEIGHTS.replace(old, new, 1).replace('agents = ["a"]', 'agents = ["a", "o", "q"]')
    with pytest.raises(ConfigError) as info:
        load_experiments(write(tmp_path, text))
    line = info.value.line()
    assert "\n" not in line
    for word in expect:
        assert word in line, line


def test_the_weights_file_loads(tmp_path):
    f = load_experiments(write(tmp_path, WEIGHTS.replace('agents = ["a"]', 'agents = ["a", "q"]')))
    assert f.agents["q"].weights_from == "o"


@pytest.fixture
def other_env(monkeypatch):
    """A second env kind, as Papers A-C and E will register theirs."""
    from tram.contract import envs

    kind = dataclasses.replace(envs.env_kinds()["paperD"], name="paperX", resolve=dict)
    monkeypatch.setitem(envs.ENV_KINDS, "paperX", kind)
    return kind


def test_agent_paired_with_an_unsupported_env_kind_fails_at_load(tmp_path, other_env):
    text = BASE.replace('env = "paperD"\nparams = { n_cars = 2 }', 'env = "paperX"')
    with pytest.raises(ConfigError) as info:
        load_experiments(write(tmp_path, text))
    line = info.value.line()
    assert "\n" not in line
    for word in ("agent 'a'", "always_yield", "scenario 's'", "'paperX'", "env kinds: paperD"):
        assert word in line, line
    # The same scenario without the experiment is fine: only pairings are checked.
    f = load_experiments(write(tmp_path, text.split("[experiments.e]")[0]))
    assert f.scenarios["s"].env == "paperX"


# --- an experiment of includes only (`thesis`) -------------------------------------------------

INCLUDES = (
    BASE
    + """
[scenarios.chain]
env = "chain"
[agents.p]
kind = "psrl"
[experiments.f]
agents = ["p"]
scenarios = ["chain"]
seeds = [0, 1]
profile = "smoke"
[experiments.all]
include = ["e", "f"]
profile = "smoke"
"""
)


def test_an_experiment_of_includes_only_plans_the_union_of_their_grids(tmp_path):
    from tram.runner.plan import plan

    f = load_experiments(write(tmp_path, INCLUDES))
    both = f.experiments["all"]
    assert (both.agents, both.scenarios, both.seeds) == ([], [], [])
    jobs = plan(f, "all")
    e, g = plan(f, "e", "smoke"), plan(f, "f", "smoke")
    # two env kinds in one plan, each job under its own experiment's name and key
    assert [(j.key, j.experiment) for j in jobs] == [
        (j.key, j.experiment) for j in [*e, *g] if j.kind == "train"
    ] + [(j.key, j.experiment) for j in [*e, *g] if j.kind == "eval"]
    assert {j.config["env"]["kind"] for j in jobs} == {"paperD", "chain"}


@pytest.mark.parametrize(
    "table, expect",
    [
        ('include = ["e", "f"]\nseeds = [0]', "missing key 'experiments.all.agents'"),
        ("include = []", "missing key 'experiments.all.agents'"),
        ('include = "e"', "'experiments.all.include' must be a array"),
    ],
)
def test_a_grid_needs_agents_scenarios_and_seeds_unless_it_only_includes(tmp_path, table, expect):
    path = write(tmp_path, INCLUDES.replace('include = ["e", "f"]', table))
    with pytest.raises(ConfigError, match=re.escape(expect)):
        load_experiments(path)


def test_the_thesis_experiment_is_every_papers_grids_with_their_keys():
    from tram.runner.plan import plan

    f = load_experiments(ROOT / "experiments.toml")
    papers = ["paperA", "paperB", "paperC", "paperD", "density", "paperE"]
    assert f.experiments["thesis"].include == papers
    for profile in ("smoke", "quick"):
        keys = [j.key for j in plan(f, "thesis", profile)]
        assert len(keys) == len(set(keys))
        assert set(keys) == {j.key for p in papers for j in plan(f, p, profile)}
