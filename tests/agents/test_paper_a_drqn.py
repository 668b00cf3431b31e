"""The DRQN's acting state and learner, and Q-masking in both Paper A agents: each
environment's LSTM state is its own (a reset slot starts from zero, the others keep theirs),
an evaluation's episodes do not depend on the batch that ran them, masked actions are never
chosen nor bootstrapped from."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from tram.agents.dqn.learner import DQNLearner
from tram.agents.paper_a.agent import DRQNAgent, PaperADQNAgent
from tram.agents.paper_a.config import DRQNConfig, PaperAConfig
from tram.agents.paper_a.learner import DRQNLearner
from tram.agents.paper_a.network import PaperANet, RecurrentPaperANet
from tram.agents.paper_a.replay import SequenceBatch
from tram.contract.rollout import evaluate

EGO, F_, N, A = 3, 6, 4, 6
D = EGO + N * F_
CFG = DRQNConfig(lstm_hidden=8, dropout=0.0, q_masking=True)


def drqn(seed: int = 0) -> RecurrentPaperANet:
    torch.manual_seed(seed)
    return RecurrentPaperANet(EGO, F_, N, A, lstm_hidden=8)


def obs(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, D)).astype(np.float32)


def test_reset_zeroes_only_the_slots_whose_episode_starts():
    agent = DRQNAgent(drqn(), CFG)
    agent.reset(np.ones(3, bool), obs(3, 0), {})
    for t in range(3):
        agent.act(obs(3, t), {})
    h, c = (s.clone() for s in agent.state)
    assert (h != 0).all(axis=1).all()
    agent.reset(np.array([False, True, False]), obs(3, 9), {})
    assert (agent.state[0][1] == 0).all() and (agent.state[1][1] == 0).all()
    for s, before in zip(agent.state, (h, c), strict=True):
        torch.testing.assert_close(s[[0, 2]], before[[0, 2]])  # the others keep theirs
    # the reset slot now acts as a fresh agent would on the same observation
    o = obs(3, 10)
    fresh = DRQNAgent(agent.network, CFG)
    fresh.reset(np.ones(3, bool), o, {})
    q, q_fresh = agent.q_values(o), fresh.q_values(o)
    np.testing.assert_allclose(q[1], q_fresh[1], rtol=1e-5, atol=1e-6)
    assert not np.allclose(q[[0, 2]], q_fresh[[0, 2]])
    # a rollout of another batch size starts over
    agent.reset(np.ones(5, bool), obs(5, 0), {})
    assert agent.act(obs(5, 1), {}).shape == (5,)


def test_learner_acting_state_is_reset_per_environment():
    learner = DRQNLearner(CFG, drqn())
    rng = np.random.default_rng(0)
    for t in range(2):
        learner.act(obs(4, t), 0.0, rng)
    h = learner.state[0].clone()
    learner.episodes_done(np.array([True, False, False, True]))
    assert (learner.state[0][[0, 3]] == 0).all()
    torch.testing.assert_close(learner.state[0][[1, 2]], h[[1, 2]])


class Recorder(DRQNAgent):
    """Records Q per (episode index, step in episode): a state leaking from the slot's last
    episode would make an episode's Q depend on the batch that ran it."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.q, self.step = {}, None

    def reset(self, new_episode, obs, info):
        super().reset(new_episode, obs, info)
        self.step = np.where(new_episode, 0, self.step if self.step is not None else 0)

    def act(self, obs, info):
        q = self.q_values(obs)
        for e, i in enumerate(np.asarray(info["next_episode_index"])):
            self.q[(int(i), int(self.step[e]))] = q[e]
        self.step = self.step + 1
        return q.argmax(-1)


def test_an_episode_does_not_depend_on_the_batch_that_ran_it():
    from tram.contract.envs import env_kinds

    env = env_kinds()["paperC"]
    params = env.resolve({"time_limit": 4.0})
    runs = []
    for batch in (2, 5):
        agent = Recorder(drqn(), CFG)
        res = evaluate(agent, lambda n: env.make_vec(params, n, 3, "observed"), 6, batch)
        runs.append((res, agent.q))
    (r2, q2), (r5, q5) = runs
    np.testing.assert_array_equal(r2.outcome, r5.outcome)
    np.testing.assert_array_equal(r2.steps, r5.steps)
    shared = [k for k in q2 if k in q5 and k[0] < 6]
    assert len(shared) > 6 * 5 and any(k[1] > 3 for k in shared)
    for k in shared:
        np.testing.assert_allclose(q2[k], q5[k], rtol=1e-5, atol=1e-6, err_msg=str(k))


def biased(net: torch.nn.Module, bias: list[float]) -> torch.nn.Module:
    """Every weight zero, Q = the head's bias whatever the input (the LSTM's h stays 0)."""
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.head.advantage.bias.copy_(torch.tensor(bias))
    return net


BEST_MASKED = [0.0, 1.0, 0.5, 0.2, 3.0, 9.0]  # actions 4 and 5 are best, and masked below
MASK = np.array([[True, True, True, True, False, False]] * 4)


@pytest.mark.parametrize("recurrent", [False, True])
def test_q_masking_chooses_only_valid_actions(recurrent):
    if recurrent:
        agent = DRQNAgent(biased(drqn(), BEST_MASKED), CFG)
        agent.reset(np.ones(4, bool), obs(4, 0), {})
    else:
        net = PaperANet(EGO, F_, N, A)
        agent = PaperADQNAgent(biased(net, BEST_MASKED), PaperAConfig(q_masking=True))
    assert (agent.act(obs(4, 0), {"action_mask": MASK}) == 1).all()  # the best valid one
    assert (agent.act(obs(4, 0), {}) == 5).all()  # no mask in info: nothing to mask
    unmasked = type(agent)(agent.network, replace(agent.config, q_masking=False))
    unmasked.reset(np.ones(4, bool), obs(4, 0), {})
    assert (unmasked.act(obs(4, 0), {"action_mask": MASK}) == 5).all()  # the penalty variant
    # exploration draws among valid actions too
    explorer = type(agent)(agent.network, agent.config, epsilon=1.0, seed=1)
    explorer.reset(np.ones(4, bool), obs(4, 0), {})
    picks = np.concatenate([explorer.act(obs(4, t), {"action_mask": MASK}) for t in range(50)])
    assert set(picks.tolist()) == {0, 1, 2, 3}
    learner_type = DRQNLearner if recurrent else DQNLearner
    learner = learner_type(agent.config, agent.network)
    picks = learner.act(
        np.stack([obs(4, 0)] * 50).reshape(200, D),
        1.0,
        np.random.default_rng(0),
        np.concatenate([MASK] * 50),
    )
    assert set(picks.tolist()) == {0, 1, 2, 3}


def sequence_batch(n: int, next_mask: np.ndarray | None) -> SequenceBatch:
    rng = np.random.default_rng(0)
    return SequenceBatch(
        obs=rng.uniform(-1, 1, (n, 5, D)).astype(np.float32),
        reset=np.zeros((n, 5), bool),
        action=np.zeros(n, np.int64),  # Q(o_L, 0) = 0
        reward=np.full(n, 0.5, np.float32),
        terminated=np.zeros(n, np.float32),
        next_mask=next_mask,
    )


@pytest.mark.parametrize("double", [True, False])
def test_target_maximises_over_valid_actions_only(double):
    cfg = replace(CFG, double=double, gamma=0.5, learning_rate=1e-9)
    for mask, best in ((MASK, 1.0), (None, 9.0)):
        learner = DRQNLearner(cfg, biased(drqn(), BEST_MASKED))
        loss = learner.update(sequence_batch(4, mask))
        assert loss == pytest.approx((0.5 + 0.5 * best) ** 2)  # (Q - y)^2, y = r + gamma max


def test_updates_fit_a_fixed_batch_of_windows():
    learner = DRQNLearner(replace(CFG, learning_rate=3e-3, target_update=10**6), drqn())
    batch = sequence_batch(32, None)
    batch.reset[:, 2] = True  # every window's episode starts at its third step
    batch.action[:] = np.arange(32) % A
    batch.reward[:] = np.linspace(-1, 1, 32)
    first = learner.update(batch)
    for _ in range(150):
        last = learner.update(batch)
    assert last < 0.1 * first and learner.grad_steps == 151
