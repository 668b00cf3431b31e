"""The Ensemble RPF training loop (Paper C Algorithm 2, §3.5) on the Paper C intersection:
one member acts per episode, every member learns from its own bootstrap subset, a timed-out
episode's last transition is never stored, and the checkpoint acts as the trained ensemble."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.ensemble.agent import RPFAgent
from tram.agents.ensemble.config import LoopConfig, split
from tram.agents.ensemble.train import train_rpf
from tram.contract.envs import env_kinds

TRAIN = {
    "members": 3,
    "num_envs": 8,
    "learning_starts": 160,
    "batch_size": 16,
    "replay_size": 2_000,
    "target_update": 50,
    "grad_steps_per_env_step": 0.25,
    "eval_every": 400,
    "eval_episodes": 12,
    "eval_batch": 12,
}
# tau_max of 1.5 s (6 decisions): most episodes time out, so truncations are frequent
PARAMS = {"time_limit": 1.5}


def _run(tmp_path, steps=800, loop=None, **train):
    kind = env_kinds()["paperC"]
    dqn, rpf, _ = split({**TRAIN, **train})
    seen = []
    result = train_rpf(
        dqn,
        rpf,
        kind,
        kind.resolve(PARAMS),
        seed=3,
        total_env_steps=steps,
        checkpoint_path=tmp_path / "rpf.pt",
        loop=loop,
        on_step=lambda st: seen.append(
            {k: v for k, v in st.items() if k != "replay"} | {"rep": st["replay"]}
        ),
    )
    return result, seen


def test_one_member_acts_per_episode_greedily(tmp_path):
    _, seen = _run(tmp_path)
    members_at_start, n_episodes = set(), 0
    current: dict[int, tuple[int, int]] = {}  # slot -> (episode index, member)
    for st in seen:
        info = st["info"]
        ep = np.asarray(info["episode_index"])  # the episode this step belonged to
        for e in range(len(ep)):
            if e in current and current[e][0] == ep[e]:
                assert st["nu"][e] == current[e][1]  # the same member all episode long
            else:
                current[e] = (int(ep[e]), int(st["nu"][e]))
                members_at_start.add(int(st["nu"][e]))
                n_episodes += 1
        # greedy on member nu's Q among the available actions (Algorithm 2 line 9)
        q = np.where(st["mask"], st["q"][st["nu"], np.arange(len(ep))], -np.inf)
        np.testing.assert_array_equal(st["actions"], q.argmax(-1))
    assert n_episodes > 50 and members_at_start == {0, 1, 2}


def test_timed_out_last_transition_is_not_stored(tmp_path):
    result, seen = _run(tmp_path)
    truncated = sum(int(np.asarray(st["info"]["outcome"] == 5).sum()) for st in seen)
    total = sum(len(st["actions"]) for st in seen)
    assert truncated > 20  # the test means something
    assert all((st["keep"] == (st["info"]["outcome"] != 5)).all() for st in seen)
    rep = seen[-1]["rep"]
    assert rep.store.added == total - truncated
    assert {n: v for s, n, v in result.metrics if s == result.env_steps}[
        "stored_transitions"
    ] == total - truncated
    # the switch stores them as truncations (terminated = 0: they bootstrap)
    _, seen2 = _run(tmp_path, steps=160, loop=LoopConfig(drop_truncated=False))
    assert seen2[-1]["rep"].store.added == sum(len(st["actions"]) for st in seen2)


def test_every_member_learns_from_its_own_bootstrap_subset(tmp_path, monkeypatch):
    from tram.agents.grouped import bootstrap

    sampled = []
    original = bootstrap.BootstrapReplay.sample

    def spy(self, batch_size, rng):
        gathered = {}
        gather = self.store.gather
        self.store.gather = lambda idx: gathered.setdefault("idx", idx) is not None and gather(idx)
        try:
            batch = original(self, batch_size, rng)
        finally:
            self.store.gather = gather
        idx = gathered["idx"]
        assert idx.shape == (self.members, batch_size)
        # member k's mini-batch holds only experiences admitted to m_k
        assert self.admitted[idx, np.arange(self.members)[:, None]].all()
        sampled.append(idx)
        return batch

    monkeypatch.setattr(bootstrap.BootstrapReplay, "sample", spy)
    result, seen = _run(tmp_path, p_add=0.5)
    assert len(sampled) == result.grad_steps > 0
    rep = seen[-1]["rep"]
    n = len(rep)
    rate = rep.admitted[:n].mean(0)
    assert np.all(np.abs(rate - 0.5) < 5 * np.sqrt(0.25 / n))  # Bernoulli(p_add) per member
    assert not (rep.admitted[:n, 0] == rep.admitted[:n, 1]).all()  # subsets differ
    last = sampled[-1]
    assert len({tuple(np.sort(r)) for r in last}) == 3  # each member its own batch


def test_checkpoint_acts_as_the_trained_ensemble_with_its_fixed_prior(tmp_path):
    result, _ = _run(tmp_path, steps=400)
    trained = result.agent
    loaded = RPFAgent.load(result.checkpoint_path, c_v_safe=0.2)
    obs = (
        np.random.default_rng(0)
        .uniform(-1, 1, (5, trained.network.trainable.ego_dim + 4 * 6))
        .astype(np.float32)
    )
    np.testing.assert_allclose(loaded.member_q(obs), trained.member_q(obs), rtol=0, atol=1e-6)
    assert loaded.fallback_action == 6  # Paper C's a_safe index, from the env
    ckpt = torch.load(result.checkpoint_path, weights_only=True)
    prior0 = RPFAgent.load(result.checkpoint_path).network.prior.state_dict()
    # the prior is part of the checkpoint and was never trained: it equals its initialisation
    from tram.agents.grouped.rpf import build_ensemble

    dqn, rpf, _ = split(TRAIN)
    fresh = build_ensemble(dqn, rpf, 3, 3, 6, 4, 6).prior.state_dict()
    for name, w in fresh.items():
        torch.testing.assert_close(prior0[name], w)
        torch.testing.assert_close(ckpt["state_dict"][f"prior.{name}"], w)
    names = {n for _, n, _ in result.metrics}
    assert {
        "goal_rate",
        "mean_return",
        "cv_mean",
        "cv_p01",
        "cv_p10",
        "cv_p90",
        "cv_p99",
        "loss",
    } <= names


def test_unknown_train_key_is_refused():
    with pytest.raises(ValueError, match="eps_decay_steps"):
        split({"eps_decay_steps": 10})  # Thompson sampling has no epsilon
