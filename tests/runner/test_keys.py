"""Run keys: every budget that changes what a job computes changes its key, and nothing else does.

A train job's key is the sha256 of its resolved config; a budget field left out of that config
would let two profiles with different training budgets share one checkpoint.
"""

from __future__ import annotations

import pytest

from tram.config.experiments import parse_experiments
from tram.runner.plan import config_key, eval_seed, plan

BASE = {"eval_episodes": 5, "train_env_steps": 1000}


def _doc(**profiles) -> dict:
    return {
        "profiles": profiles,
        "scenarios": {"s": {"env": "paperD", "params": {"n_cars": 2}}},
        "agents": {
            "d": {"kind": "dqn", "train": {"batch_size": 32}},
            "e": {"kind": "dqn", "params": {"observation": "oracle"}},
            "y": {"kind": "always_yield"},
        },
        "experiments": {
            "x": {"agents": ["d", "e", "y"], "scenarios": ["s"], "seeds": [0, 1], "profile": "a"}
        },
    }


def _jobs(tmp_path, profile: str, **profiles):
    f = parse_experiments(_doc(**profiles), tmp_path / "experiments.toml")
    jobs = plan(f, "x", profile)
    train = {(j.agent, j.seed): j for j in jobs if j.kind == "train"}
    evals = {(j.agent, j.seed): j for j in jobs if j.kind == "eval"}
    return train, evals


@pytest.mark.parametrize(
    "changed",
    [
        {"train_env_steps": 2000},
        {"train": {"dqn": {"eval_every": 500}}},
        {"train": {"dqn": {"learning_rate": 3e-4}}},
        {"agent_train": {"d": {"grad_steps_per_env_step": 0.5}}},
    ],
)
def test_a_different_training_budget_gives_different_train_keys(tmp_path, changed):
    train_a, _ = _jobs(tmp_path, "a", a=BASE, b={**BASE, **changed})
    train_b, evals_b = _jobs(tmp_path, "b", a=BASE, b={**BASE, **changed})
    assert train_a.keys() == train_b.keys() == {("d", 0), ("d", 1), ("e", 0), ("e", 1)}
    touched = ["d"] if "agent_train" in changed else ["d", "e"]
    for agent in ("d", "e"):
        for seed in (0, 1):
            same = train_a[agent, seed].key == train_b[agent, seed].key
            assert same is (agent not in touched), (agent, seed, changed)
    # the eval jobs of a retrained agent point at the new checkpoint
    for seed in (0, 1):
        assert evals_b["d", seed].depends_on == train_b["d", seed].key
        assert evals_b["d", seed].config["weights"] == train_b["d", seed].key


def test_train_config_carries_the_budget_it_runs_with(tmp_path):
    prof = {
        **BASE,
        "train_env_steps": 1234,
        "train": {"dqn": {"eval_every": 77}},
        "agent_train": {"d": {"gamma": 0.9}},
    }
    train, _ = _jobs(tmp_path, "a", a=prof)
    job = train["d", 1]
    assert job.config["job"] == "train" and job.config["seed"] == 1
    assert job.config["total_env_steps"] == 1234
    assert job.config["agent"]["train"]["eval_every"] == 77
    assert job.config["agent"]["train"]["gamma"] == 0.9
    assert job.config["agent"]["train"]["batch_size"] == 32  # the agent's own train table
    assert train["e", 1].config["agent"]["train"]["gamma"] == 0.95  # agent_train reaches d only
    assert job.key == config_key(job.config)


@pytest.mark.parametrize(
    "changed, train_same",
    [
        ({"eval_episodes": 9}, True),
        ({"eval_batch": 3}, True),  # results do not depend on the batch size (per-episode seeding)
        ({"description": "other words"}, True),
        ({"train_env_steps": 999}, False),
    ],
)
def test_eval_keys_follow_eval_budgets_and_their_checkpoint(tmp_path, changed, train_same):
    train_a, evals_a = _jobs(tmp_path, "a", a=BASE, b={**BASE, **changed})
    train_b, evals_b = _jobs(tmp_path, "b", a=BASE, b={**BASE, **changed})
    assert all((train_a[k].key == train_b[k].key) is train_same for k in train_a)
    for (agent, seed), job in evals_a.items():
        # a scripted agent's evaluation depends on no training; a trained one's on its checkpoint
        same = "eval_episodes" not in changed and (agent == "y" or train_same)
        assert (job.key == evals_b[agent, seed].key) is same, (agent, seed)
    for k, job in evals_b.items():
        assert job.config["episodes"] == changed.get("eval_episodes", 5)
        assert job.config["episode_seed"] == eval_seed(k[1]) == 1_000_003 + k[1]


def test_seeds_and_agents_never_share_a_key(tmp_path):
    train, evals = _jobs(tmp_path, "a", a=BASE)
    keys = [j.key for j in train.values()] + [j.key for j in evals.values()]
    assert len(keys) == len(set(keys)) == 4 + 6
    assert evals["y", 0].depends_on is None and evals["y", 0].config["weights"] is None
    assert evals["y", 0].config["agent"]["train"] == {}  # scripted agents take no train budget


def test_max_seeds_keeps_the_first_seeds(tmp_path):
    train, evals = _jobs(tmp_path, "a", a={**BASE, "max_seeds": 1})
    assert set(train) == {("d", 0), ("e", 0)} and set(evals) == {("d", 0), ("e", 0), ("y", 0)}


def test_env_steps_in_a_family_or_agent_table_sets_that_trainings_budget(tmp_path):
    """`env_steps` in train.<family> / agent_train.<agent> replaces train_env_steps for those
    trainings only; it is a budget, so it reaches total_env_steps and never the train table."""
    plain, _ = _jobs(tmp_path, "a", a=BASE)
    fam, _ = _jobs(tmp_path, "a", a={**BASE, "train": {"dqn": {"env_steps": 3000}}})
    one, evals = _jobs(
        tmp_path,
        "a",
        a={**BASE, "train": {"dqn": {"env_steps": 3000}}, "agent_train": {"e": {"env_steps": 7}}},
    )
    assert {k: j.config["total_env_steps"] for k, j in fam.items()} == {
        ("d", 0): 3000,
        ("d", 1): 3000,
        ("e", 0): 3000,
        ("e", 1): 3000,
    }
    assert one["d", 0].config["total_env_steps"] == 3000  # the family value
    assert one["e", 0].config["total_env_steps"] == 7  # the agent's wins over its family's
    for jobs in (fam, one):
        for job in jobs.values():
            assert "env_steps" not in job.config["agent"]["train"]
    # the same budget written as train_env_steps gives the same run keys
    same, _ = _jobs(tmp_path, "a", a={**BASE, "train_env_steps": 3000})
    assert {k: j.key for k, j in same.items()} == {k: j.key for k, j in fam.items()}
    assert all(plain[k].key != fam[k].key for k in plain)
    assert evals["e", 0].config["weights"] == one["e", 0].key
    assert "env_steps" not in evals["d", 0].config["agent"]["train"]


@pytest.mark.parametrize("bad", [0, -5, 2.5, "many", True])
def test_env_steps_must_be_a_positive_integer(tmp_path, bad):
    from tram.errors import ConfigError

    with pytest.raises(ConfigError, match="env_steps must be a positive integer"):
        _jobs(tmp_path, "a", a={**BASE, "agent_train": {"d": {"env_steps": bad}}})
