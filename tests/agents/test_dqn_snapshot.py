"""Resumable training at the unit level: the snapshot file, the replay buffer's state, and a
training interrupted after a snapshot that, run again, goes on from it (the episodes running
at the snapshot are not kept, so it is not bit-identical to an uninterrupted run)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_dqn_train import TOY, TOY_KIND

from tram.agents.dqn import ReplayBuffer
from tram.agents.dqn.snapshot import Snapshot
from tram.agents.dqn.train import train


def test_snapshot_loads_only_its_own_training(tmp_path):
    snap = Snapshot(tmp_path / "sub" / "s.pt", every=100)
    assert snap.load({"seed": 1}) is None  # nothing saved yet
    snap.save({"seed": 1}, {"x": torch.tensor([1.0, 2.0]), "n": 3})
    assert not (tmp_path / "sub" / "s.pt.tmp").exists()  # written whole, then renamed
    state = snap.load({"seed": 1})
    assert state["n"] == 3 and state["identity"] == {"seed": 1}
    torch.testing.assert_close(state["x"], torch.tensor([1.0, 2.0]))
    assert snap.load({"seed": 2}) is None  # another training's snapshot is never resumed
    snap.remove()
    assert not snap.path.exists()
    snap.remove()  # removing twice is fine


@pytest.mark.parametrize("members", [None, 2])
def test_replay_state_round_trip_keeps_the_filled_part_and_cursor(members):
    lead = () if members is None else (members,)
    buf = ReplayBuffer(8, 3, n_actions=2, members=members)
    n = 5
    obs = np.arange(np.prod(lead, dtype=int) * n * 3, dtype=np.float32).reshape(*lead, n, 3)
    buf.add_batch(
        obs,
        np.ones((*lead, n), np.int64),
        np.full((*lead, n), 0.5, np.float32),
        np.zeros((*lead, n, 3), np.float32),
        np.zeros((*lead, n), np.float32),
        np.zeros((*lead, n, 2), bool),
    )
    state = buf.state_dict()
    assert (state["pos"], state["size"], state["added"]) == (5, 5, 5)
    assert state["obs"].shape == (*lead, 5, 3)  # only the filled slots
    other = ReplayBuffer(8, 3, n_actions=2, members=members)
    other.load_state_dict(state)
    assert (other.pos, other.size, other.added) == (5, 5, 5)
    for a in ("obs", "next_obs", "action", "reward", "terminated", "next_mask"):
        np.testing.assert_array_equal(getattr(other, a), getattr(buf, a), err_msg=a)
    state["obs"][...] = -9.0  # the state is a copy, not a view of the buffer
    assert (buf.obs != -9.0).all()


def test_replay_sample_draws_every_stored_slot_and_refuses_empty():
    buf = ReplayBuffer(4, 1, members=2)
    with pytest.raises(ValueError, match="^cannot sample from an empty replay buffer$"):
        buf.sample(3, np.random.default_rng(0))
    k = np.arange(2 * 3, dtype=np.float32).reshape(2, 3, 1)
    buf.add_batch(
        k, np.zeros((2, 3), np.int64), np.zeros((2, 3), np.float32), k, np.zeros((2, 3), np.float32)
    )
    for rng in (np.random.default_rng(1), [np.random.default_rng(2), np.random.default_rng(3)]):
        batch = buf.sample(200, rng)
        assert batch.obs.shape == (2, 200, 1)
        for m in range(2):
            assert set(batch.obs[m, :, 0].tolist()) == {3.0 * m, 3.0 * m + 1, 3.0 * m + 2}


def _cfg():
    return TOY.__class__(
        **{
            **TOY.to_dict(),
            "eval_every": 400,
            "eval_episodes": 40,
            "eval_batch": 40,
            "learning_starts": 128,
        }
    )


def test_interrupted_training_resumes_to_the_same_result(tmp_path):
    cfg, total = _cfg(), 1_600
    whole = train(
        cfg,
        TOY_KIND,
        {},
        seed=3,
        observation="observed",
        total_env_steps=total,
        checkpoint_path=tmp_path / "whole.pt",
    )
    snap = Snapshot(tmp_path / "snap.pt", every=480)

    class Stop(Exception):
        pass

    def stop_after_snapshot(step, _total):
        if snap.path.exists():
            raise Stop

    with pytest.raises(Stop):
        train(
            cfg,
            TOY_KIND,
            {},
            seed=3,
            observation="observed",
            total_env_steps=total,
            checkpoint_path=tmp_path / "cut.pt",
            snapshot=snap,
            on_progress=stop_after_snapshot,
        )
    saved = torch.load(snap.path, weights_only=False)
    assert saved["env_steps"] == 480 and saved["identity"]["seeds"] == [3]
    resumed = train(
        cfg,
        TOY_KIND,
        {},
        seed=3,
        observation="observed",
        total_env_steps=total,
        checkpoint_path=tmp_path / "cut.pt",
        snapshot=snap,
    )
    assert resumed.resumed_from == 480 and whole.resumed_from == 0
    assert resumed.env_steps == whole.env_steps == total
    assert resumed.grad_steps == whole.grad_steps  # the same schedule of gradient steps
    assert abs(resumed.episodes - whole.episodes) <= cfg.num_envs  # counts kept, not restarted
    # the learning curve up to the snapshot is the saved one, the rest is new
    assert [m for m in resumed.metrics if m[0] <= 480 and m[1] != "wall_time_s"] == [
        m for m in whole.metrics if m[0] <= 480 and m[1] != "wall_time_s"
    ]
    assert [m[:2] for m in whole.metrics] == [m[:2] for m in resumed.metrics]


def test_snapshots_are_saved_every_interval_and_not_at_the_end(tmp_path, monkeypatch):
    saved_at = []

    class Counting(Snapshot):
        def save(self, identity, state):
            saved_at.append(state["env_steps"])
            return super().save(identity, state)

    cfg = _cfg()  # 16 envs: 160 env steps are 10 batch steps
    train(
        cfg,
        TOY_KIND,
        {},
        seed=3,
        observation="observed",
        total_env_steps=800,
        checkpoint_path=tmp_path / "c.pt",
        snapshot=Counting(tmp_path / "s.pt", every=160),
    )
    assert saved_at == [160, 320, 480, 640]  # 800 is the end: the checkpoint, no snapshot


def test_a_batch_larger_than_the_buffer_keeps_its_newest_and_the_ring_goes_on():
    buf = ReplayBuffer(5, 1)
    z = np.zeros((7, 1), np.float32)
    idx = buf.add_batch(z, np.arange(7), np.zeros(7), z, np.zeros(7))
    np.testing.assert_array_equal(idx, [2, 3, 4, 0, 1])  # the newest 5 of 7, ring order kept
    np.testing.assert_array_equal(buf.action, [5, 6, 2, 3, 4])
    assert buf.size == 5 and buf.added == 7
    nxt = buf.add_batch(z[:1], np.array([7]), np.zeros(1), z[:1], np.zeros(1))
    np.testing.assert_array_equal(nxt, [2])  # overwrites the oldest kept (action 2)
    np.testing.assert_array_equal(buf.action, [5, 6, 7, 3, 4])


def test_a_snapshot_goes_into_new_nested_folders(tmp_path):
    snap = Snapshot(tmp_path / "a" / "b" / "s.pt", every=1)
    snap.save({"id": 1}, {"x": 2})
    assert snap.load({"id": 1})["x"] == 2 and snap.load({"id": 2}) is None
