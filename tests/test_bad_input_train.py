"""Training hyperparameters in experiments.toml (an agent's `train` table, a profile's
`train.<family>` and `agent_train.<agent>` overrides) are checked when the file loads: a value
of the wrong type, out of range or an unknown key is refused with one line naming the file, the
table, the value and a fix, exit 2, before any database exists. They used to reach training
(`learning_rate = "fast"`: a TypeError traceback and a failed run) or train silently
(`gamma = 7.0`, `learning_starts = -256`)."""

from __future__ import annotations

import json

import pytest

from tests.cli_helpers import tram
from tests.conftest import ROOT
from tram.config import load_experiments
from tram.errors import ConfigError

#: A tiny DQN training, so that a value the loader let through fails (or trains) in seconds.
DQN_TRAIN = {
    "num_envs": 4,
    "learning_starts": 8,
    "batch_size": 4,
    "replay_size": 64,
    "eval_every": 32,
    "eval_episodes": 2,
    "eval_batch": 2,
}
RPF_TRAIN = {**DQN_TRAIN, "members": 2}


def _inline(table: dict) -> str:
    return "{ " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in table.items()) + " }"


def _toml(agent: dict, family: dict | None = None, agent_train: dict | None = None) -> str:
    """One tiny experiment `x` of agent `learner` (dqn) or `ens` (rpf) under profile `tiny`."""
    rpf = "members" in agent
    name, kind, env = ("ens", "rpf", "paperC") if rpf else ("learner", "dqn", "paperD")
    profile = ["eval_episodes = 2", "eval_batch = 2", "train_env_steps = 32"]
    if family is not None:
        profile.append(f"train.{kind} = {_inline(family)}")
    if agent_train is not None:
        profile.append(f"agent_train = {{ {name} = {_inline(agent_train)} }}")
    return "\n".join(
        [
            "[profiles.tiny]",
            *profile,
            "[scenarios.s]",
            f'env = "{env}"',
            f"[agents.{name}]",
            f'kind = "{kind}"',
            f"train = {_inline(agent)}",
            "[experiments.x]",
            f'agents = ["{name}"]',
            'scenarios = ["s"]',
            "seeds = [0]",
            'profile = "tiny"',
        ]
    )


def _refused(tmp_path, toml: str, *parts: str) -> str:
    """`tram sweep x` on `toml` exits 2 with one line naming the file and `parts`, and leaves
    no database behind."""
    exp = tmp_path / "experiments.toml"
    exp.write_text(toml)
    db = tmp_path / "tram.db"
    r = tram("sweep", "x", "-e", exp, "--db", f"sqlite:///{db}", "--workers", "0")
    line = r.output.strip()
    assert r.exit_code == 2, r.output
    assert "\n" not in line and "Traceback" not in line, r.output
    assert line.startswith(f"error: {exp}: "), line
    for part in parts:
        assert part in line, (part, line)
    assert not db.exists()
    return line


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            {"learning_rate": "fast"},
            "learning_rate must be a number, got 'fast' (e.g. learning_rate = 0.0001, its default)",
        ),
        ({"learning_rate": -1.0}, "learning_rate must be a finite number > 0, got -1.0"),
        ({"learning_rate": 0}, "learning_rate must be a finite number > 0, got 0"),
        ({"gamma": 7.0}, "gamma must be in [0, 1], got 7.0 (e.g. gamma = 0.95, its default)"),
        ({"learning_starts": -256}, "learning_starts must be >= 0, got -256"),
        ({"eps_start": 1.5}, "eps_start must be in [0, 1] (a probability), got 1.5"),
        ({"eps_decay_steps": -1}, "eps_decay_steps must be >= 0"),
        ({"eval_every": 0}, "eval_every must be >= 1, got 0"),
        ({"huber_delta": 0.0}, "huber_delta must be a finite number > 0, got 0.0"),
        ({"max_grad_norm": -1.0}, "max_grad_norm must be >= 0 (0 disables clipping), got -1.0"),
        ({"grad_steps_per_env_step": 0.0}, "grad_steps_per_env_step must be a finite number > 0"),
        ({"replay_size": 64.0}, "replay_size must be an integer, got 64.0"),
        ({"double": 1}, "double must be true or false, got 1 (e.g. double = true, its default)"),
        ({"car_hidden": [32, 0]}, "car_hidden must be a list of widths >= 1, got [32, 0]"),
        ({"gama": 0.9}, "unknown DQNConfig key 'gama'; valid keys: batch_size, "),
    ],
)
def test_a_bad_agent_train_value_is_refused_at_load(tmp_path, override, message):
    _refused(tmp_path, _toml({**DQN_TRAIN, **override}), "'agents.learner.train': " + message)


def test_a_bad_value_in_a_profiles_family_table_names_that_table(tmp_path):
    _refused(
        tmp_path,
        _toml(DQN_TRAIN, family={"gamma": 7.0}),
        "'profiles.tiny.train.dqn', applied to agent 'learner': gamma must be in [0, 1], got 7.0",
    )


def test_an_unknown_key_in_a_profiles_family_table_names_that_table(tmp_path):
    _refused(
        tmp_path,
        _toml(DQN_TRAIN, family={"learning_rte": 1e-3}),
        "'profiles.tiny.train.dqn', applied to agent 'learner': unknown DQNConfig key "
        "'learning_rte'",
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"learning_rate": "fast"}, "learning_rate must be a number, got 'fast'"),
        ({"learning_starts": -256}, "learning_starts must be >= 0, got -256"),
        ({"env_steps": 0}, "env_steps must be a positive integer, got 0 (e.g. env_steps = 32)"),
    ],
)
def test_a_bad_value_in_a_profiles_agent_table_names_that_table(tmp_path, override, message):
    _refused(
        tmp_path,
        _toml(DQN_TRAIN, agent_train=override),
        "'profiles.tiny.agent_train.learner': " + message,
    )


def test_an_agent_override_is_checked_after_its_family_table(tmp_path):
    """The family table is fine; the agent's override on top of it is the culprit."""
    _refused(
        tmp_path,
        _toml(DQN_TRAIN, family={"eps_end": 0.1}, agent_train={"eps_end": -0.1}),
        "'profiles.tiny.agent_train.learner': eps_end must be in [0, 1]",
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        # the example is Paper C's value (the rpf table's default), not Paper D's 0.0001
        (
            {"learning_rate": "fast"},
            "learning_rate must be a number, got 'fast' (e.g. learning_rate = 0.0005, its default)",
        ),
        ({"gamma": 1.5}, "gamma must be in [0, 1], got 1.5 (e.g. gamma = 0.99, its default)"),
        ({"prior_scale": -1.0}, "prior_scale must be a finite number >= 0, got -1.0"),
        ({"members": 2.0}, "members must be an integer, got 2.0 (e.g. members = 10, its default)"),
        ({"drop_truncated": 1}, "drop_truncated must be true or false, got 1"),
    ],
)
def test_a_bad_rpf_train_value_is_refused_at_load(tmp_path, override, message):
    _refused(tmp_path, _toml({**RPF_TRAIN, **override}), "'agents.ens.train': " + message)


def test_a_bad_value_in_a_profiles_rpf_table_names_that_table(tmp_path):
    _refused(
        tmp_path,
        _toml(RPF_TRAIN, family={"p_add": 0.0}),
        "'profiles.tiny.train.rpf', applied to agent 'ens': p_add must be in (0, 1], got 0.0",
    )


# --- the repository's experiments.toml -------------------------------------------------------

SOURCE = (ROOT / "experiments.toml").read_text()
QUICK_DQN = "train.dqn = { eps_decay_steps = 50_000, eval_every = 10_000, eval_episodes = 200 }"


def _load(tmp_path, old: str, new: str):
    assert SOURCE.count(old) == 1
    path = tmp_path / "experiments.toml"
    path.write_text(SOURCE.replace(old, new))
    return load_experiments(path)


def test_the_quick_profiles_dqn_table_is_checked_for_every_agent_of_the_family(tmp_path):
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, QUICK_DQN, "train.dqn = { gamma = 7.0 }")
    assert err.value.problem.endswith(
        "'profiles.quick.train.dqn', applied to agent 'oracle-dqn': gamma must be in [0, 1], "
        "got 7.0 (e.g. gamma = 0.95, its default)"
    )


@pytest.mark.parametrize(
    "table",
    [
        "{ gamma = 1.0, eps_decay_steps = 0, learning_starts = 0, max_grad_norm = 0.0 }",
        "{ gamma = 0, eps_start = 0, eps_end = 1, learning_rate = 1 }",
    ],
)
def test_the_ends_of_the_ranges_are_accepted_and_kept_as_written(tmp_path, table):
    from tram.runner.plan import plan

    f = _load(tmp_path, QUICK_DQN, f"train.dqn = {table}")
    job = next(j for j in plan(f, "paperD", "quick") if j.kind == "train" and j.agent == "qid")
    train = job.config["agent"]["train"]
    if "learning_rate = 1 " in table:  # an integer stays one: run keys are not re-typed
        assert train["learning_rate"] == 1 and isinstance(train["learning_rate"], int)
        assert isinstance(train["gamma"], int)
    else:
        assert train["gamma"] == 1.0 and train["eps_decay_steps"] == 0
