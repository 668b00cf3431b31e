"""What the training loop records and honours beyond learning: the learning-curve rows of every
evaluation, Q-masking's masks (final and fallback), a snapshot resumed only by its own training,
the network's car slots, and the identity scaler."""

from __future__ import annotations

import numpy as np
import pytest
from test_dqn_train import TOY, TOY_KIND, ToyCrossing

import tram.agents.dqn as dqn
import tram.agents.dqn.train as train_mod
from tram.agents.dqn import DQNConfig, InputScaler
from tram.agents.dqn.schedules import LinearSchedule
from tram.agents.dqn.snapshot import Snapshot
from tram.agents.dqn.train import train

CFG = DQNConfig.from_dict(
    {
        **TOY.to_dict(),
        "eval_every": 400,
        "eval_episodes": 40,
        "eval_batch": 40,
        "learning_starts": 128,
    }
)


def _train(tmp_path, cfg=CFG, total=800, **kw):
    return train(
        cfg,
        kw.pop("kind", TOY_KIND),
        {},
        seed=kw.pop("seed", 1),
        observation="observed",
        total_env_steps=total,
        checkpoint_path=tmp_path / "c.pt",
        **kw,
    )


def test_every_evaluation_records_epsilon_loss_episodes_and_wall_time(tmp_path):
    res = _train(tmp_path)
    rows = {(s, n): v for s, n, v in res.metrics}
    eps = LinearSchedule(CFG.eps_start, CFG.eps_end, CFG.eps_decay_steps)
    for step in (400, 800):
        assert rows[step, "epsilon"] == pytest.approx(eps(step))
        assert rows[step, "loss"] > 0
        assert rows[step, "wall_time_s"] > 0
    assert rows[800, "train_episodes"] == res.episodes > rows[400, "train_episodes"] > 0
    assert rows[800, "wall_time_s"] >= rows[400, "wall_time_s"]
    assert res.timing["evaluate"] > 0 and res.episodes == int(res.episodes)


class MaskedToy(ToyCrossing):
    """The toy crossing whose info masks "go" (action 0) where c <= 0: a masked agent can never
    collide. `final` chooses whether info also carries final_action_mask."""

    final = True

    def _mask(self, obs):
        return np.stack([obs[:, 4] > 0, np.ones(len(obs), bool)], axis=1)

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        return obs, {**info, "action_mask": self._mask(obs)}

    def step(self, actions):
        obs, reward, term, trunc, info = super().step(actions)
        info["action_mask"] = self._mask(obs)
        if self.final:
            info["final_action_mask"] = self._mask(info["final_obs"])
        return obs, reward, term, trunc, info


def _masked_kind(final: bool):
    cls = type("M", (MaskedToy,), {"final": final})
    return TOY_KIND.__class__(
        **{**TOY_KIND.__dict__, "make_vec": lambda params, n, seed, obs: cls(n, seed, obs)}
    )


@pytest.mark.parametrize("final", [True, False])
def test_q_masking_stores_the_masks_of_the_next_observations(tmp_path, monkeypatch, final):
    stored = []

    class Recording(train_mod.ReplayBuffer):
        def add_batch(self, obs, action, reward, next_obs, terminated, next_mask=None):
            m = None if next_mask is None else next_mask.copy()
            stored.append((obs.copy(), next_obs.copy(), m))
            return super().add_batch(obs, action, reward, next_obs, terminated, next_mask)

    monkeypatch.setattr(train_mod, "ReplayBuffer", Recording)
    cfg = DQNConfig.from_dict({**CFG.to_dict(), "q_masking": True})
    res = _train(tmp_path, cfg, total=400, kind=_masked_kind(final))
    assert stored and all(m is not None for *_, m in stored)
    for t, (_, next_obs, mask) in enumerate(stored[:-1]):  # (K=1, E, ..)
        # final_action_mask: the mask of the stored next observation; without it the loop
        # falls back to action_mask, the mask of the observation it acts on next
        seen = next_obs if final else stored[t + 1][0]
        np.testing.assert_array_equal(mask[..., 0], seen[..., 4] > 0)
        assert mask[..., 1].all()
    rows = {(s, n): v for s, n, v in res.metrics}
    assert rows[400, "collision_rate"] == 0.0  # masked acting never goes where c <= 0
    # without q_masking no mask is stored even though the env gives them
    stored.clear()
    _train(tmp_path, CFG, total=64, kind=_masked_kind(final))
    assert all(m is None for *_, m in stored)


def test_a_snapshot_is_resumed_only_by_the_same_training(tmp_path):
    snap = Snapshot(tmp_path / "s.pt", every=160)

    class Stop(Exception):
        pass

    def stop(step, _total):
        if snap.path.exists():
            raise Stop

    with pytest.raises(Stop):
        _train(tmp_path, total=800, snapshot=snap, on_progress=stop)
    saved = snap.path.read_bytes()
    other = DQNConfig.from_dict({**CFG.to_dict(), "learning_rate": 5e-4})
    for kw in ({"total": 960}, {"cfg": other}, {"seed": 2}):  # budget, config, seed differ
        snap.path.write_bytes(saved)  # every training writes its own snapshots there
        assert _train(tmp_path, snapshot=snap, **{"total": 800, **kw}).resumed_from == 0, kw
    snap.path.write_bytes(saved)
    assert _train(tmp_path, total=800, snapshot=snap).resumed_from == 160


def test_network_has_a_slot_per_observed_car(tmp_path):
    from tram.sim.paper_d.kind import PAPER_D

    cfg = DQNConfig.from_dict(
        {
            **CFG.to_dict(),
            "num_envs": 4,
            "eval_episodes": 4,
            "eval_batch": 4,
            "learning_starts": 8,
            "eval_every": 16,
        }
    )
    res = train(
        cfg,
        PAPER_D,
        {"n_cars": 2, "n_obs_cars": 3},
        seed=0,
        observation="observed",
        total_env_steps=16,
        checkpoint_path=tmp_path / "d.pt",
    )
    net = res.agent.network
    assert (net.n_cars, net.car_features, net.obs_dim) == (3, 2, 4 + 3 * 2)


def test_identity_scaler_leaves_every_feature_as_it_is():
    sc = InputScaler.identity(2, 3, 2)
    assert sc.ego_scale == (1.0, 1.0) and sc.car_scale == (1.0, 1.0, 1.0) and sc.n_cars == 2
    x = np.array([[5.0, -2.0, 1.0, 2.0, 3.0, -1.0, -1.0, -1.0]], np.float32)
    np.testing.assert_array_equal(sc(x), x)


def test_lazy_train_names():
    # (once tram.agents.dqn.train is imported, the package attribute `train` is that module)
    assert dqn.__getattr__("train") is train_mod.train
    assert dqn.TrainResult is train_mod.TrainResult
    with pytest.raises(AttributeError, match="nope"):
        dqn.nope  # noqa: B018


def test_q_masking_acts_only_on_allowed_actions_while_training(tmp_path):
    """Exploration and greedy acting both obey the mask of the observation acted on, from the
    reset's mask on through every step's (eps_start = 1: random actions at first)."""
    got = []  # (the mask the env offered, the actions it received)

    class Checked(MaskedToy):
        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed, options=options)
            self.offered = info["action_mask"]
            return obs, info

        def step(self, actions):
            got.append((self.offered.copy(), np.asarray(actions).copy()))
            out = super().step(actions)
            self.offered = out[4]["action_mask"]
            return out

    kind = TOY_KIND.__class__(
        **{**TOY_KIND.__dict__, "make_vec": lambda params, n, seed, obs: Checked(n, seed, obs)}
    )
    cfg = DQNConfig.from_dict({**CFG.to_dict(), "q_masking": True, "eps_start": 1.0})
    _train(tmp_path, cfg, total=400, kind=kind)
    forbidden = sum(int((~m[:, 0]).sum()) for m, _ in got)
    assert len(got) > 25 and forbidden > 100  # training steps and evaluation steps, often masked
    for mask, actions in got:
        assert not (actions == 0)[~mask[:, 0]].any()


def test_stage_timings_add_up_on_a_clock_that_ticks_once_per_reading(tmp_path, monkeypatch):
    """No wall-clock assertion: train.py's clock advances by one per reading, so every stage
    and every evaluation spans at least one tick, and the stages fit in the wall time."""
    ticks = iter(range(10**9))

    class Clock:
        @staticmethod
        def perf_counter():
            return float(next(ticks))

    monkeypatch.setattr(train_mod, "time", Clock)
    res = _train(tmp_path, total=1200)  # evaluations at 400, 800 and 1200
    n_batches, n_evals = 1200 // CFG.num_envs, 3
    assert {s for s, n, _ in res.metrics if n == "epsilon"} == {400, 800, 1200}
    for stage in ("act", "simulate", "store", "learn"):
        assert res.timing[stage] >= n_batches, stage
    assert res.timing["evaluate"] >= n_evals  # summed over evaluations, not the last one
    assert sum(res.timing.values()) <= res.wall_time_s
    walls = [v for _, n, v in res.metrics if n == "wall_time_s"]
    assert walls == sorted(walls) and walls[-1] <= res.wall_time_s


def test_q_masking_learns_from_the_stored_next_masks(tmp_path, monkeypatch):
    sampled = []

    class Recording(train_mod.ReplayBuffer):
        def sample(self, batch_size, rng):
            batch = super().sample(batch_size, rng)
            sampled.append(batch.next_mask)
            return batch

    monkeypatch.setattr(train_mod, "ReplayBuffer", Recording)
    cfg = DQNConfig.from_dict({**CFG.to_dict(), "q_masking": True})
    _train(tmp_path, cfg, total=400, kind=_masked_kind(True))
    assert sampled and all(m is not None for m in sampled)  # the targets are masked too
    assert not all(m.all() for m in sampled)  # "go" is masked where c <= 0


def test_train_every_n_batches_takes_n_batches_worth_of_gradient_steps(tmp_path):
    """grad_steps_per_env_step = 0.25 over 16 envs is 4 steps per batch; learning every 2nd
    batch step takes 8 at a time. From 128 env steps (batch 8) to 800 (batch 50) the even
    batches are 8, 10, ..., 50: 22 of them, 176 gradient steps."""
    cfg = DQNConfig.from_dict({**CFG.to_dict(), "train_every": 2})
    assert (cfg.num_envs, cfg.grad_steps_per_env_step, cfg.learning_starts) == (16, 0.25, 128)
    assert _train(tmp_path, cfg, total=800).grad_steps == 22 * 8
