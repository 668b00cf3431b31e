"""`drop_truncated` (Paper C §3.5): the DQN baseline does not store a timed-out episode's last
transition; the default (Paper D) stores it, and leaves every existing run key unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from test_dqn_train import TOY, TOY_KIND

import tram.agents.dqn.train as train_mod
from tram.agents.dqn import DQNConfig
from tram.agents.dqn.train import train, train_group


def _stored(monkeypatch, tmp_path, drop: bool):
    stored = []

    class Recording(train_mod.ReplayBuffer):
        def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None):
            stored.append(
                (
                    np.asarray(action).reshape(-1).copy(),
                    np.asarray(terminated).reshape(-1).copy(),
                    np.asarray(next_obs).reshape(-1, np.shape(next_obs)[-1]).copy(),
                )
            )
            return super().add_batch(obs, action, reward, next_obs, terminated, next_mask)

    monkeypatch.setattr(train_mod, "ReplayBuffer", Recording)
    cfg = DQNConfig.from_dict(
        {
            **TOY.to_dict(),
            "eps_start": 1.0,
            "eps_end": 1.0,
            "learning_starts": 10**9,
            "eval_episodes": 10,
            "normalize": False,
            "drop_truncated": drop,
        }
    )
    train(
        cfg,
        TOY_KIND,
        {},
        seed=3,
        observation="observed",
        total_env_steps=800,
        checkpoint_path=tmp_path / f"t{drop}.pt",
    )
    actions = np.concatenate([a for a, _, _ in stored])
    nxt = np.concatenate([n for _, _, n in stored])
    # the toy env's 3rd yield times out: its o' shows the step counter k = 3 (obs[0] = 1)
    timeouts = (actions == 1) & np.isclose(nxt[:, 0], 1.0)
    return len(actions), int(timeouts.sum())


def test_drop_truncated_stores_no_timed_out_last_transition(tmp_path, monkeypatch):
    n_keep, timeouts_keep = _stored(monkeypatch, tmp_path, drop=False)
    n_drop, timeouts_drop = _stored(monkeypatch, tmp_path, drop=True)
    assert n_keep == 800 and timeouts_keep > 20  # default: every transition, timeouts too
    assert timeouts_drop == 0  # dropped: not one timed-out last transition in replay
    # same seed, same random policy: exactly the timeouts are missing
    assert n_drop == n_keep - timeouts_keep


def test_default_keeps_the_key_and_true_is_in_it():
    assert "drop_truncated" not in DQNConfig().to_dict()  # Paper D's keys unchanged
    on = DQNConfig.from_dict({"drop_truncated": True})
    assert on.to_dict()["drop_truncated"] is True
    assert DQNConfig.from_dict(on.to_dict()) == on  # checkpoints round-trip


def test_drop_truncated_refuses_a_seed_group(tmp_path):
    cfg = DQNConfig.from_dict({**TOY.to_dict(), "drop_truncated": True})
    with pytest.raises(ValueError, match="one seed per execution"):
        train_group(
            cfg,
            TOY_KIND,
            {},
            seeds=[0, 1],
            observation="observed",
            total_env_steps=16,
            checkpoint_paths=[tmp_path / "a.pt", tmp_path / "b.pt"],
        )
