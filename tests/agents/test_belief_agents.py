"""Belief agents of Paper D (QPF, QID, QMDP, QMDP-IE): Q from a belief, kinds, training smoke."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tram.agents.dqn import DQNAgent, DQNConfig, build_network
from tram.agents.paper_d.belief_agents import QMDPAgent, QMDPIEAgent, load_qpf_dqn
from tram.belief.params import FilterParams
from tram.belief.particle_filter import BeliefState
from tram.contract.agents import agent_kinds
from tram.contract.rollout import evaluate
from tram.sim.paper_d.kind import PAPER_D, scaler
from tram.sim.paper_d.observation import layout_for_mode
from tram.sim.paper_d.params import IntersectionParams
from tram.sim.paper_d.vector_env import IntersectionVecEnv

OBSERVED = layout_for_mode("observed", 4)
ORACLE = layout_for_mode("oracle", 4)
KINDS = {k: agent_kinds()[k] for k in ("qpf", "qid", "qmdp", "qmdp_ie")}
SMALL = dict(
    num_envs=4,
    learning_starts=32,
    batch_size=8,
    replay_size=300,
    eval_every=10**9,
    eval_episodes=4,
    eval_batch=4,
    eps_decay_steps=100,
)


def random_oracle(seed=0) -> DQNAgent:
    torch.manual_seed(seed)
    cfg = DQNConfig()
    net = build_network(cfg, ORACLE.ego_dim, ORACLE.car_features, ORACLE.n_cars, 2)
    for p in net.parameters():  # larger weights so Q differs clearly between states
        torch.nn.init.normal_(p, std=0.5)
    return DQNAgent(net, cfg, "oracle", scaler=scaler(IntersectionParams(), ORACLE))


def belief(M=10, p=(12.0, 30.0), v=(4.0, 5.0), yld=(True, False), logw=None) -> BeliefState:
    s = BeliefState.empty(1, M, 4)
    s.ids[0, :2] = [1, 2]
    s.p[0, :, :2] = p
    s.v[0, :, :2] = v
    s.yld[0, :, :2] = yld
    if logw is not None:
        s.logw[0] = logw
    return s


EGO = np.array([[40.0, 26.5, 5.0, 0.0]], np.float32)


def oracle_obs(p, v, yld):
    cars = np.full((4, 4), -1.0)
    for n, (pp, vv, yy) in enumerate(sorted(zip(p, v, yld))):
        cars[n] = [pp, vv, 1.0 - yy, float(yy)]
    return np.concatenate([EGO[0], cars.ravel()])[None].astype(np.float32)


def test_qmdp_on_a_concentrated_belief_is_the_oracle_q():
    oracle = random_oracle()
    agent = QMDPAgent(oracle, OBSERVED)
    q = agent.q_from_belief(EGO, None, belief())
    np.testing.assert_allclose(
        q, oracle.q_values(oracle_obs((12.0, 30.0), (4.0, 5.0), (True, False))), rtol=1e-5
    )


def test_qmdp_is_the_weighted_mean_over_particles():
    oracle = random_oracle(1)
    s = belief(M=4)
    s.yld[0, :2, 0] = False  # two particles say car 1 takes way
    s.logw[0] = np.log([0.1, 0.2, 0.3, 0.4])
    q = QMDPAgent(oracle, OBSERVED).q_from_belief(EGO, None, s)
    q_tw = oracle.q_values(oracle_obs((12.0, 30.0), (4.0, 5.0), (False, False)))
    q_yd = oracle.q_values(oracle_obs((12.0, 30.0), (4.0, 5.0), (True, False)))
    np.testing.assert_allclose(q, 0.3 * q_tw + 0.7 * q_yd, rtol=1e-5)


@pytest.mark.parametrize("threshold, expect_yield", [(0.5, True), (0.8, False)])
def test_qmdp_ie_threshold(threshold, expect_yield):
    oracle = random_oracle(2)
    s = belief(M=10)
    s.yld[0, :4, 0] = False  # car 1: P(yield) = 0.6; car 2: P(yield) = 0
    agent = QMDPIEAgent(oracle, OBSERVED, zeta_threshold=threshold)
    cars = np.array([[[12.0, 4.0], [30.0, 5.0], [-1, -1], [-1, -1]]])
    q = agent.q_from_belief(EGO, cars, s)
    np.testing.assert_allclose(
        q, oracle.q_values(oracle_obs((12.0, 30.0), (4.0, 5.0), (expect_yield, False))), rtol=1e-5
    )
    other = oracle.q_values(oracle_obs((12.0, 30.0), (4.0, 5.0), (not expect_yield, False)))
    assert not np.allclose(q, other)  # the test can tell the two estimates apart


def test_kinds_resolve_and_flags():
    assert set(KINDS) == {"qpf", "qid", "qmdp", "qmdp_ie"}
    assert not KINDS["qmdp"].trainable and KINDS["qmdp"].uses_weights_from
    assert KINDS["qmdp_ie"].thresholds == ("zeta_threshold",) and KINDS["qmdp_ie"].uses_weights_from
    params, train = KINDS["qid"].resolve({"xi": 0.1}, {"batch_size": 32})
    assert params["xi"] == 0.1 and params["n_particles"] == 100 and train["batch_size"] == 32
    assert train["learning_rate"] == DQNConfig().learning_rate
    with pytest.raises(ValueError, match="bogus"):
        KINDS["qpf"].resolve({"bogus": 1}, {})
    with pytest.raises(ValueError, match="bogus_train"):
        KINDS["qid"].resolve({}, {"bogus_train": 1})
    with pytest.raises(ValueError):
        KINDS["qmdp"].resolve({}, {"batch_size": 3})
    assert KINDS["qmdp"].resolve({}, {}) == KINDS["qmdp"].resolve(
        KINDS["qmdp"].resolve({}, {})[0], {}
    )


def test_qmdp_kinds_build_from_an_oracle_checkpoint(tmp_path):
    path = tmp_path / "oracle.pt"
    random_oracle().save(path)
    params, _ = KINDS["qmdp_ie"].resolve({"n_particles": 20, "resample_threshold": 15}, {})
    ie = KINDS["qmdp_ie"].build(params, OBSERVED, path, {"zeta_threshold": 0.9})
    assert ie.zeta_threshold == 0.9
    assert KINDS["qmdp_ie"].build(params, OBSERVED, path, {}).zeta_threshold == 0.8
    qmdp = KINDS["qmdp"].build(params, OBSERVED, path, {})
    res = evaluate(qmdp, lambda n: IntersectionVecEnv(None, n, seed=5), 4, batch_size=4)
    assert len(res) == 4
    names = {n for _, n, _ in qmdp.metrics()}
    assert {"intention_brier", "intention_logloss"} <= names
    assert all(isinstance(t, int) and t % 2 == 0 for t, _, _ in qmdp.metrics())
    with pytest.raises(ValueError):
        KINDS["qmdp"].build(params, OBSERVED, None, {})


@pytest.mark.parametrize("kind", ["qid", "qpf"])
def test_qid_qpf_train_save_load(kind, tmp_path):
    params, train = KINDS[kind].resolve({"n_particles": 12, "resample_threshold": 9}, SMALL)
    path = tmp_path / f"{kind}.pt"
    out = KINDS[kind].train(
        params, train, env=PAPER_D, env_params={}, seed=0, total_env_steps=120, checkpoint_path=path
    )
    assert path.exists() and out.env_steps >= 120 and out.grad_steps > 0
    agent = KINDS[kind].build(params, OBSERVED, path, {})
    if kind == "qpf":
        dqn = load_qpf_dqn(path)
        assert dqn.network.n_particles == 12
        x = np.random.default_rng(0).normal(size=(3, dqn.network.obs_dim)).astype(np.float32)
        np.testing.assert_allclose(dqn.q_values(x), agent.dqn.q_values(x))
    res = evaluate(agent, lambda n: IntersectionVecEnv(None, n, seed=1), 4, batch_size=4)
    assert len(res) == 4 and agent.metrics()


def test_qpf_depth_mean_equals_per_particle_mean():
    from tram.agents.paper_d.qpf_network import build_particle_network

    torch.manual_seed(0)
    cfg = DQNConfig()
    net = build_particle_network(cfg, 4, 4, 4, 2, n_particles=3)
    flat = build_network(cfg, 4, 4, 4, 2)
    flat.load_state_dict(net.state_dict())
    x = torch.randn(2, 4 + 3 * 16)
    w = torch.full((2, 3), 1 / 3)
    q = net(torch.cat([x, w], 1))
    per = torch.stack(
        [flat(torch.cat([x[:, :4], x[:, 4 + 16 * m : 4 + 16 * (m + 1)]], 1)) for m in range(3)], 1
    )
    torch.testing.assert_close(q, per.mean(1))


@pytest.mark.parametrize(
    "kind, backend", [("qmdp_ie", "auto"), ("qmdp_ie", "numpy"), ("qmdp", "auto")]
)
def test_belief_agent_episodes_do_not_depend_on_batch_size(kind, backend):
    """The filter's noise is keyed by (seed, episode, step, car, particle), so an episode gives the
    same belief, actions and outcome whatever the batch size or slot that ran it."""
    oracle = random_oracle(3)
    fp = FilterParams(n_particles=20, resample_threshold=15, backend=backend)
    runs = {}
    for batch in (1, 7, 32):
        agent = (
            QMDPIEAgent(oracle, OBSERVED, 0.5, fp, seed=4)
            if kind == "qmdp_ie"
            else QMDPAgent(oracle, OBSERVED, fp, seed=4)
        )
        runs[batch] = evaluate(
            agent, lambda n: IntersectionVecEnv(None, n, seed=11), 40, batch_size=batch
        )
    ref = runs[1]
    assert (
        len(set(ref.outcome.tolist())) > 1 and len(set(ref.steps.tolist())) > 1
    )  # the agent is not trivial
    for batch in (7, 32):
        r = runs[batch]
        np.testing.assert_array_equal(r.index, ref.index)
        np.testing.assert_array_equal(r.outcome, ref.outcome, err_msg=f"batch {batch}")
        np.testing.assert_array_equal(r.steps, ref.steps, err_msg=f"batch {batch}")
        np.testing.assert_array_equal(
            r.episode_return, ref.episode_return, err_msg=f"batch {batch}"
        )
        np.testing.assert_array_equal(r.time, ref.time, err_msg=f"batch {batch}")
