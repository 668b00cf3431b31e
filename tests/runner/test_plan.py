"""Sweep planning: stable keys, train/eval split, threshold axes multiply eval jobs only."""

import dataclasses

import pytest

from tram.config.experiments import parse_experiments
from tram.contract import agents as registry
from tram.runner.plan import config_key, plan


def test_config_key_is_canonical_and_stable():
    a = {"b": [1, 2.5], "a": {"y": True, "x": "s"}}
    b = {"a": {"x": "s", "y": True}, "b": [1, 2.5]}
    assert config_key(a) == config_key(b)
    assert len(config_key(a)) == 64
    assert config_key(a) != config_key({**a, "b": [1, 2.6]})


def test_key_golden_value():
    import hashlib

    assert (
        config_key({"z": 1, "a": [1.5, "x"]})
        == hashlib.sha256(b'{"a":[1.5,"x"],"z":1}').hexdigest()
    )


@pytest.fixture
def fake_trainable(monkeypatch):
    """A trainable kind with a threshold axis, as dqn + QMDP-IE will be."""
    base = registry.AGENT_KINDS["always_yield"]
    kind = dataclasses.replace(
        base, name="fake_trained", trainable=True, thresholds=("zeta_threshold",)
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "fake_trained", kind)
    return kind


DOC = {
    "profiles": {
        "smoke": {"eval_episodes": 5, "train_env_steps": 10},
        "big": {"eval_episodes": 50, "train_env_steps": 10},
    },
    "scenarios": {
        "s": {"env": "paperD", "params": {"n_cars": 2}},
        "o": {"env": "paperD", "params": {"n_cars": 2, "overtake": True}, "trained_on": "s"},
    },
    "agents": {"y": {"kind": "always_yield"}, "t": {"kind": "fake_trained"}},
    "experiments": {
        "e": {
            "agents": ["y", "t"],
            "scenarios": ["s", "o"],
            "seeds": [0, 1, 2],
            "profile": "smoke",
            "thresholds": {"zeta_threshold": [0.5, 0.8, 0.9]},
        }
    },
}


def test_plan_expands_grid(tmp_path, fake_trainable):
    f = parse_experiments(DOC, tmp_path / "x.toml")
    jobs = plan(f, "e")
    train = [j for j in jobs if j.kind == "train"]
    evals = [j for j in jobs if j.kind == "eval"]
    # One training per seed: the overtake scenario reuses the checkpoint trained on "s".
    assert len(train) == 3
    assert {j.scenario for j in train} == {"s"}
    # Scripted agent: 2 scenarios x 3 seeds, no threshold axis; trained: x 3 thresholds.
    assert len([j for j in evals if j.agent == "y"]) == 6
    assert len([j for j in evals if j.agent == "t"]) == 18
    train_keys = {j.key for j in train}
    assert all(j.depends_on in train_keys for j in evals if j.agent == "t")
    assert all(j.depends_on is None for j in evals if j.agent == "y")
    assert len({j.key for j in jobs}) == len(jobs)
    # Stable across planning calls.
    assert [j.key for j in plan(f, "e")] == [j.key for j in jobs]


def test_profile_changes_eval_keys_not_semantics(tmp_path, fake_trainable):
    f = parse_experiments(DOC, tmp_path / "x.toml")
    small = {j.key for j in plan(f, "e", "smoke") if j.kind == "eval"}
    big = {j.key for j in plan(f, "e", "big") if j.kind == "eval"}
    assert not small & big
    # Same training budget in both profiles: the training runs are shared.
    assert {j.key for j in plan(f, "e", "smoke") if j.kind == "train"} == {
        j.key for j in plan(f, "e", "big") if j.kind == "train"
    }


def test_default_params_are_resolved_into_the_key(tmp_path):
    doc = {
        **DOC,
        "agents": {"y": {"kind": "always_yield"}},
        "experiments": {
            "e": {"agents": ["y"], "scenarios": ["s"], "seeds": [0], "profile": "smoke"}
        },
    }
    f = parse_experiments(doc, tmp_path / "x.toml")
    (job,) = plan(f, "e")
    assert job.config["env"]["params"]["n_cars"] == 2
    assert job.config["env"]["params"]["T_stop"] == 10.0  # thesis default filled in


def test_profile_agent_train_overrides_one_agent(tmp_path, fake_trainable):
    doc = {
        **DOC,
        "agents": {**DOC["agents"], "u": {"kind": "fake_trained"}},
        "profiles": {"smoke": {**DOC["profiles"]["smoke"], "agent_train": {"t": {"seed_note": 1}}}},
    }
    doc["experiments"] = {"e": {**DOC["experiments"]["e"], "agents": ["t", "u"]}}
    # fake_trained resolves like a scripted agent, which rejects any train table: the
    # override must reach agent t only, and is refused when the file loads (not when planned)
    from tram.errors import ConfigError

    with pytest.raises(ConfigError, match=r"'profiles\.smoke\.agent_train\.t': scripted"):
        parse_experiments(doc, tmp_path / "x.toml")


def test_profile_agent_train_unknown_agent(tmp_path):
    from tram.errors import ConfigError

    doc = {
        **DOC,
        "agents": {"y": {"kind": "always_yield"}},
        "profiles": {"smoke": {"agent_train": {"ghost": {"x": 1}}}},
        "experiments": {},
    }
    with pytest.raises(ConfigError, match="agent_train.ghost.*unknown agent"):
        parse_experiments(doc, tmp_path / "x.toml")


def test_profile_train_overrides_reach_only_their_family(tmp_path, monkeypatch):
    """A new trainable kind of another family is never handed DQN keys (issue 7, item 6)."""

    def strict_resolve(params, train):
        if set(train) - {"horizon"}:
            raise ValueError(f"unknown train keys {sorted(set(train) - {'horizon'})}")
        return params, {"horizon": 10, **train}

    base = registry.AGENT_KINDS["always_yield"]
    toy = dataclasses.replace(
        base, name="toy", trainable=True, resolve=strict_resolve, train_family="toy"
    )
    monkeypatch.setitem(registry.AGENT_KINDS, "toy", toy)
    doc = {
        "profiles": {"p": {"train": {"dqn": {"eval_every": 77}, "toy": {"horizon": 3}}}},
        "scenarios": {"s": {"env": "paperD"}},
        "agents": {"d": {"kind": "dqn"}, "t": {"kind": "toy"}},
        "experiments": {
            "e": {"agents": ["d", "t"], "scenarios": ["s"], "seeds": [0], "profile": "p"}
        },
    }
    jobs = {
        j.agent: j
        for j in plan(parse_experiments(doc, tmp_path / "x.toml"), "e")
        if j.kind == "train"
    }
    assert jobs["t"].config["agent"]["train"] == {"horizon": 3}
    assert jobs["d"].config["agent"]["train"]["eval_every"] == 77


def test_profile_train_must_name_a_family(tmp_path):
    from tram.errors import ConfigError

    doc = {
        "profiles": {"p": {"train": {"eval_every": 77}}},
        "scenarios": {},
        "agents": {},
        "experiments": {},
    }
    with pytest.raises(ConfigError, match=r"profiles.p.train.eval_every.*families: dqn"):
        parse_experiments(doc, tmp_path / "x.toml")


def test_an_eval_jobs_config_names_its_job_seed_and_episodes(tmp_path, fake_trainable):
    from tram.runner.plan import eval_seed

    f = parse_experiments(DOC, tmp_path / "x.toml")
    evals = [j for j in plan(f, "e") if j.kind == "eval"]
    assert {j.seed for j in evals} == {0, 1, 2}
    for j in evals:
        c = j.config
        assert (c["job"], c["seed"], c["episode_seed"]) == ("eval", j.seed, eval_seed(j.seed))
        assert c["episodes"] == 5
