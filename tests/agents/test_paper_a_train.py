"""Paper A's kinds end to end on a car-set env kind (Paper C's intersection: 6 actions, an
action mask): resolve, train (one seed, a seed group, resumed from a snapshot), build from the
checkpoint and evaluate; bad train keys refused in one line."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.dqn.snapshot import Snapshot
from tram.agents.paper_a.agent import DRQNAgent, PaperADQNAgent, load
from tram.agents.paper_a.config import DRQNConfig
from tram.agents.paper_a.kinds import STG_DQN, STG_DRQN
from tram.agents.paper_a.train import train_paper_a
from tram.contract.envs import env_kinds
from tram.contract.rollout import evaluate

TINY = {
    "num_envs": 4,
    "learning_starts": 32,
    "grad_steps_per_env_step": 0.5,
    "target_update": 20,
    "eval_every": 10**6,
    "eval_episodes": 2,
    "eval_batch": 2,
    "car_hidden": [8, 8],
    "ego_hidden": [4],
    "joint_hidden": [8],
    "q_masking": True,
}


@pytest.fixture(scope="module")
def paper_c():
    env = env_kinds()["paperC"]
    return env, env.resolve({"time_limit": 5.0})


@pytest.mark.parametrize("kind", [STG_DQN, STG_DRQN], ids=lambda k: k.name)
def test_a_short_training_runs_and_its_checkpoint_acts(kind, paper_c, tmp_path):
    env, params = paper_c
    agent_params, train = kind.resolve({}, dict(TINY, lstm_hidden=8) if kind is STG_DRQN else TINY)
    out = kind.train(
        agent_params,
        train,
        env=env,
        env_params=params,
        seed=0,
        total_env_steps=160,
        checkpoint_path=tmp_path / "a.pt",
    )
    # learning from env step 32 on: 33 batch steps of 4 transitions, half a gradient step each
    assert out.env_steps == 160 and out.grad_steps == 66
    assert {"goal_rate", "collision_rate", "loss", "mean_return"} <= {n for _, n, _ in out.metrics}
    assert np.isfinite([v for _, n, v in out.metrics if n == "loss"]).all()
    agent = kind.build(agent_params, None, out.checkpoint)
    assert type(agent) is (DRQNAgent if kind is STG_DRQN else PaperADQNAgent)
    assert agent.name == kind.name and agent.config.q_masking
    res = evaluate(agent, lambda n: env.make_vec(params, n, 5, "observed"), 3, batch_size=3)
    assert len(res) == 3


def test_drqn_seed_group_members_train_as_alone_and_resume(paper_c, tmp_path):
    env, params = paper_c
    cfg = DRQNConfig.from_dict(dict(TINY, lstm_hidden=8, dropout=0.0))
    run = dict(observation="observed", total_env_steps=96)
    group = train_paper_a(
        cfg, env, params, seeds=[1, 2], checkpoint_paths=[tmp_path / "g1", tmp_path / "g2"], **run
    )
    alone = train_paper_a(cfg, env, params, seeds=[2], checkpoint_paths=[tmp_path / "a2"], **run)
    obs = env.make_vec(params, 4, 9, "observed").reset()[0]
    q = [load(r.checkpoint_path).q_values(obs) for r in (group[1], alone[0])]
    np.testing.assert_allclose(q[0], q[1], rtol=1e-4, atol=1e-5)
    # resumable: a snapshot holds the sequence replay and goes on from where it was taken
    snap = Snapshot(tmp_path / "snap.pt", every=48)
    first = train_paper_a(
        cfg, env, params, seeds=[2], checkpoint_paths=[tmp_path / "s"], snapshot=snap, **run
    )
    saved = torch.load(snap.path, weights_only=False)
    assert saved["env_steps"] == 48 and saved["replay"]["size"] == 12
    again = train_paper_a(
        cfg, env, params, seeds=[2], checkpoint_paths=[tmp_path / "s"], snapshot=snap, **run
    )
    assert (first[0].resumed_from, again[0].resumed_from) == (0, 48)
    assert again[0].grad_steps == first[0].grad_steps


def test_resolved_tables_and_which_envs_they_act_in(paper_c):
    env, _ = paper_c
    _, dqn = STG_DQN.resolve({}, {})
    _, drqn = STG_DRQN.resolve({}, {"seq_len": 8})
    assert {"shared", "experience_replay", "car_ego_dim", "dropout", "q_masking"} <= set(dqn)
    assert "seq_len" not in dqn and drqn["seq_len"] == 8 and drqn["lstm_hidden"] == 64
    assert (dqn["shared"], dqn["experience_replay"], dqn["dropout"]) == (True, True, 0.2)
    _, no_replay = STG_DRQN.resolve({}, {"experience_replay": False, "batch_size": 16})
    assert no_replay["replay_size"] == 16  # the memory is the latest batch only
    assert STG_DQN.supports(env) and STG_DRQN.supports(env) and STG_DQN.train_family == "dqn"
    assert not STG_DQN.supports(env_kinds()["chain"])  # a flat observation


@pytest.mark.parametrize(
    "kind, train, message",
    [
        (STG_DQN, {"seq_len": 4}, "^unknown stg_dqn train key 'seq_len'; valid keys: batch_size"),
        (STG_DRQN, {"sequence": 4}, "^unknown stg_drqn train key 'sequence'"),
        (STG_DRQN, {"seq_len": 0}, "^seq_len must be >= 1"),
        (STG_DRQN, {"seq_len": 2.5}, "^seq_len must be an integer, got 2.5"),
        (STG_DQN, {"shared": "yes"}, "^shared must be true or false, got 'yes'"),
        (STG_DQN, {"dropout": 1.5}, r"^dropout must be in \[0, 1\)"),
        (STG_DQN, {"car_reduce": "max"}, "^car_reduce must be 'flatten' for Paper A's network"),
        (STG_DQN, {"car_hidden": []}, "^car_hidden needs at least one width"),
        (STG_DQN, {"car_ego_dim": -2}, "^car_ego_dim must be >= -1"),
        (STG_DRQN, {"drop_truncated": True}, "^drop_truncated must be false for stg_drqn"),
    ],
)
def test_bad_train_keys_are_refused_in_one_line(kind, train, message):
    with pytest.raises(ValueError, match=message) as err:
        kind.resolve({}, train)
    assert "\n" not in str(err.value)


def test_a_flat_env_kind_is_refused(tmp_path):
    with pytest.raises(ValueError, match="^Paper A's agents need a car-set observation"):
        train_paper_a(
            DRQNConfig(),
            env_kinds()["chain"],
            {},
            seeds=[0],
            observation="observed",
            total_env_steps=1,
            checkpoint_paths=[tmp_path / "x"],
        )
