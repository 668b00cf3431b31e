"""A seed's training run does not depend on the seeds it trains beside (issue: one learner over
a member axis). Seed 9 is trained alone (train(), a group of one) and as member 2 of a group of
5 for 1,000 environment steps on the Paper D intersection. Its checkpoint must match within
1e-5 (float32 roundoff: the batched matmuls of a group of one and of five sum in different
orders; measured 3e-7), its evaluation outcomes and training episodes exactly, its mean loss
to 1e-5 relative."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNConfig
from tram.agents.dqn.train import train, train_group

HAS_SIM = importlib.util.find_spec("tram.sim.paper_d.vector_env") is not None
GROUP = (5, 2, 9, 4, 7)
CFG = DQNConfig(
    num_envs=8,
    learning_starts=200,
    grad_steps_per_env_step=0.5,
    batch_size=32,
    target_update=100,
    learning_rate=1e-3,
    eps_decay_steps=1_000,
    max_grad_norm=10.0,
    eval_every=500,
    eval_episodes=30,
    eval_batch=30,
    replay_size=2_000,
)


def _learned(metrics):
    return [(s, n, v) for s, n, v in metrics if n != "wall_time_s"]  # clocks differ


@pytest.mark.skipif(not HAS_SIM, reason="tram.sim.paper_d.vector_env not available")
def test_a_seed_alone_and_inside_a_group_of_five_learn_the_same(tmp_path):
    from tram.contract.envs import env_kinds
    from tram.sim.paper_d.params import IntersectionParams

    kind, params = env_kinds()["paperD"], IntersectionParams(n_cars=2).to_dict()
    alone = train(
        CFG,
        kind,
        params,
        seed=9,
        observation="observed",
        total_env_steps=1_000,
        checkpoint_path=tmp_path / "alone.pt",
    )
    group = train_group(
        CFG,
        kind,
        params,
        seeds=GROUP,
        observation="observed",
        total_env_steps=1_000,
        checkpoint_paths=[tmp_path / f"g{s}.pt" for s in GROUP],
    )
    inside = group[GROUP.index(9)]
    # 101 batch steps of 8 envs from env step 200 on, 0.5 gradient steps per transition
    assert alone.grad_steps == inside.grad_steps == 404 and alone.episodes == inside.episodes > 0
    a = torch.load(alone.checkpoint_path, weights_only=True)
    b = torch.load(inside.checkpoint_path, weights_only=True)
    assert a["layout"] == b["layout"] and a["config"] == b["config"]
    for name, w in a["state_dict"].items():
        torch.testing.assert_close(b["state_dict"][name], w, rtol=0, atol=1e-5, msg=name)
    exact = lambda m: [r for r in _learned(m) if r[1] != "loss"]
    assert exact(alone.metrics) == exact(inside.metrics)  # outcome rates, return, episodes
    loss = lambda m: [v for _, n, v in m if n == "loss"]
    np.testing.assert_allclose(loss(inside.metrics), loss(alone.metrics), rtol=1e-5)
    assert {"goal_rate", "collision_rate", "loss"} <= {n for _, n, _ in alone.metrics}
    # the neighbours really are other runs: other weights and other training episodes
    c = torch.load(group[0].checkpoint_path, weights_only=True)["state_dict"]
    assert not torch.allclose(c["joint.layers.0.weight"], a["state_dict"]["joint.layers.0.weight"])
    assert (
        len({r.episodes for r in group}) > 1 or len({str(_learned(r.metrics)) for r in group}) > 1
    )


def test_train_group_wants_one_checkpoint_per_seed(tmp_path):
    with pytest.raises(ValueError, match="one checkpoint path per seed"):
        train_group(
            CFG,
            None,
            {},
            seeds=(1, 2),
            observation="observed",
            total_env_steps=10,
            checkpoint_paths=[tmp_path / "x.pt"],
        )


def test_group_replay_streams_match_a_run_of_its_own():
    """The numpy stream of member k draws exactly what a single run's generator draws."""
    from tram.agents.dqn import ReplayBuffer

    buf1 = ReplayBuffer(50, 3, members=1)
    buf3 = ReplayBuffer(50, 3, members=3)
    rows = np.arange(150, dtype=np.float32).reshape(3, 50, 1).repeat(3, -1)
    buf3.add_batch(rows, np.zeros((3, 50), np.int64), rows[..., 0], rows, np.zeros((3, 50)))
    buf1.add_batch(
        rows[1:2], np.zeros((1, 50), np.int64), rows[1:2, :, 0], rows[1:2], np.zeros((1, 50))
    )
    one = buf1.sample(16, [np.random.default_rng(4)])
    three = buf3.sample(16, [np.random.default_rng(s) for s in (8, 4, 6)])
    np.testing.assert_array_equal(three.obs[1], one.obs[0])
