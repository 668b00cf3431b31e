"""The DRQN's sequence replay: windows of seq_len steps of one environment whose first steps
warm up the LSTM and whose last transition is the loss's; windows never reach into another
episode (the state is reset where the episode starts), before the first stored row, or into
overwritten rows; the latest-transitions-only memory of the no-replay ablation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.paper_a.network import RecurrentPaperANet
from tram.agents.paper_a.replay import SequenceReplay

L = 4


def fill(buf: SequenceReplay, lengths: list[list[int]], steps: int, members: int | None = None):
    """Add `steps` batch steps; env e runs episodes of lengths[e % len(lengths)] (cycled). obs = [episode id,
    step in episode, env], next_obs = [episode id, step + 1, env]; the action is the step."""
    E = buf.num_envs
    ep = np.zeros(E, int)
    k = np.zeros(E, int)
    which = np.zeros(E, int)
    lead = () if members is None else (members,)
    for _ in range(steps):
        o = np.stack([ep, k, np.arange(E)], -1).astype(np.float32)
        nxt = o.copy()
        nxt[:, 1] += 1
        cyc = [lengths[e % len(lengths)] for e in range(E)]  # env e's episode lengths
        length = np.array([cyc[e][which[e] % len(cyc[e])] for e in range(E)])
        done = k + 1 == length
        b = lambda x: np.broadcast_to(x, lead + x.shape)  # noqa: E731
        buf.add_batch(b(o), b(k), b(np.zeros(E, np.float32)), b(nxt), b(done.astype(np.float32)))
        buf.episodes_done(b(done))
        k = np.where(done, 0, k + 1)
        which += done
        ep = np.where(done, ep + 100, ep)  # a new id per episode
    return buf


def all_windows(buf: SequenceReplay):
    return buf.gather(np.arange(len(buf)))


def check_windows(batch) -> None:
    """Each window: from its last reset on, the steps are consecutive steps of the last
    transition's episode; that reset is at the episode's first step or at the window's first."""
    for o, reset, action in zip(batch.obs, batch.reset, batch.action, strict=True):
        ep, step = o[-2, 0], o[-2, 1]
        assert action == step  # the loss's transition is the window's last
        assert o[-1, 0] == ep and o[-1, 1] == step + 1  # then its successor o'
        assert not reset[-1]
        r = int(np.flatnonzero(reset[:-1]).max())
        assert r == max(0, L - 1 - int(step)), (o, reset)  # warm-up: up to L - 1 earlier steps
        np.testing.assert_array_equal(o[r:-1, 0], ep)
        np.testing.assert_array_equal(o[r:-1, 1], np.arange(step - (L - 1 - r), step + 1))


def test_windows_warm_up_on_earlier_steps_of_the_same_episode_only():
    buf = fill(SequenceReplay(10_000, 3, num_envs=2, seq_len=L), [[3, 5, 1], [6, 2]], steps=40)
    batch = all_windows(buf)
    assert batch.obs.shape == (80, L + 1, 3) and batch.reset.shape == (80, L + 1)
    check_windows(batch)
    # mid-episode windows hold L steps of their episode and no reset after the first step
    deep = batch.obs[:, -2, 1] >= L - 1
    assert deep.any() and not batch.reset[deep, 1:].any()
    # an episode's first transition is sampled too (no warm-up): none is skipped
    assert (batch.obs[:, -2, 1] == 0).sum() == sum(buf.start[: buf.size].ravel())


def test_windows_before_the_first_row_and_after_wrapping_use_stored_rows_only():
    # 3 rows so far: the window of the oldest row cannot reach back further
    buf = fill(SequenceReplay(100, 3, num_envs=1, seq_len=L), [[50]], steps=3)
    check_windows(all_windows(buf))
    # 5 rows end windows, 3 more are kept for their warm-up; 30 steps overwrote the oldest
    buf = fill(SequenceReplay(5, 3, num_envs=1, seq_len=L), [[7, 4]], steps=30)
    assert (buf.rows, len(buf)) == (5 + L - 1, 5)
    batch = all_windows(buf)
    check_windows(batch)
    # only the 5 newest transitions end windows, each with all of its stored warm-up steps
    newest = buf.obs[(buf.pos - 1 - np.arange(5)) % buf.rows, 0, 1]
    np.testing.assert_array_equal(batch.obs[:, -2, 1], newest)


def test_no_replay_memory_is_the_latest_batch():
    # experience_replay = false: replay_size = batch_size = 4 transitions of 2 envs: 2 rows
    buf = fill(SequenceReplay(4, 3, num_envs=2, seq_len=L), [[9]], steps=20)
    assert len(buf) == 4
    batch = buf.sample(64, np.random.default_rng(0))
    assert set(batch.obs[:, -2, 1].tolist()) == {18 % 9, 19 % 9}  # the last 2 batch steps
    check_windows(batch)


def test_reset_window_gives_the_q_of_its_episode_alone():
    buf = fill(SequenceReplay(1000, 3, num_envs=2, seq_len=L), [[2, 3], [5]], steps=12)
    batch = all_windows(buf)
    torch.manual_seed(0)
    net = RecurrentPaperANet(1, 1, 1, 2, lstm_hidden=4, car_hidden=(3,), ego_hidden=(2,))
    x = torch.from_numpy(batch.obs) / 100.0
    q, _ = net(x, torch.from_numpy(batch.reset))
    for i in range(len(batch.obs)):
        r = int(np.flatnonzero(batch.reset[i]).max())
        alone, _ = net(x[i : i + 1, r:])  # the episode's steps only, from a zero state
        torch.testing.assert_close(q[i, -2:], alone[0, -2:])


def test_members_sample_their_own_buffers():
    buf = fill(SequenceReplay(100, 3, num_envs=2, seq_len=L, members=2), [[4]], steps=9, members=2)
    buf.obs[1] += 0.5  # member 1's rows differ
    rngs = [np.random.default_rng(0), np.random.default_rng(1)]
    batch = buf.sample(6, rngs)
    assert batch.obs.shape == (2, 6, L + 1, 3) and batch.reset.shape == (2, 6, L + 1)
    assert (batch.obs[1, :, :-1, 0] % 1 == 0.5).all() and (batch.obs[0, :, :-1, 0] % 1 == 0).all()
    # member k's indices come from its own generator, as in a run of its own
    alone = fill(SequenceReplay(100, 3, num_envs=2, seq_len=L), [[4]], steps=9)
    np.testing.assert_array_equal(batch.obs[0], alone.sample(6, np.random.default_rng(0)).obs)


def test_state_round_trip_and_refusals():
    buf = fill(SequenceReplay(20, 3, num_envs=2, seq_len=L), [[3]], steps=7)
    other = SequenceReplay(20, 3, num_envs=2, seq_len=L)
    other.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(all_windows(other).obs, all_windows(buf).obs)
    assert other._starts.all()  # a resumed training starts fresh episodes
    with pytest.raises(ValueError, match="^a sequence replay stores all 2 environments'"):
        buf.add_batch(np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros((1, 3)), np.zeros(1))
    with pytest.raises(ValueError, match="^cannot sample from an empty replay buffer$"):
        SequenceReplay(4, 3, 2).sample(1, np.random.default_rng(0))
