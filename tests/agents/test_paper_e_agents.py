"""Paper E's learners: source fits, MLEMTRL, Meta-MLEMTRL and PSRL run directly (no runner)."""

from __future__ import annotations

import numpy as np
import pytest

from tram.agents.paper_e.models import load_model
from tram.agents.paper_e.online import Oracle, replan_steps
from tram.contract.agents import agent_kinds
from tram.contract.envs import env_kinds

CHAIN_SOURCES = [{"slip": 0.01}, {"slip": 0.2}, {"slip": 0.5}]
LQR62 = {"n_bodies": 6, "n_actuators": 2}
LQR_SOURCES = [{"task_seed": 100 + i} for i in range(4)]


def _train(kind, env, env_params, tmp_path, name, steps, seed=0, sources=None, **train):
    k = agent_kinds()[kind]
    params, tr = k.resolve({}, train)
    extra = {"sources": {"sources": sources}} if sources is not None else {}
    return k.train(
        params,
        tr,
        env=env_kinds()[env],
        env_params=env_kinds()[env].resolve(env_params),
        seed=seed,
        total_env_steps=steps,
        checkpoint_path=tmp_path / name,
        **extra,
    )


def _sources(env, base, sources, tmp_path, seed=0, **train):
    return [
        _train("model_fit", env, {**base, **s}, tmp_path, f"src{i}", 4000, seed, **train).checkpoint
        for i, s in enumerate(sources)
    ]


def _target(base, sources, setting, **extra):
    return {**base, "target": {"setting": setting, "sources": sources, **extra}}


def test_source_fits_recover_their_task_and_true_fits_are_exact(tmp_path):
    chain = _train("model_fit", "chain", {"slip": 0.2}, tmp_path, "c", 20_000)
    lqr = _train("model_fit", "lqr", {"task_seed": 3}, tmp_path, "l", 2_000)
    exact = _train("model_fit", "chain", {"slip": 0.2}, tmp_path, "t", 100, fit="true")
    assert chain.summary["model_error_l1"] < 0.3  # sampling error over 50 entries, 20k steps
    assert lqr.summary["model_error_l1"] < 1e-9  # noise-free linear steps: least squares is exact
    assert exact.summary["model_error_l1"] == 0.0
    model, meta = load_model(exact.checkpoint)
    assert meta["env"] == "chain" and meta["task"]["slip"] == 0.2
    assert np.allclose(model["P"].sum(axis=-1), 1.0)


def test_mlemtrl_weights_converge_to_a_realisable_lqr_targets_draw(tmp_path):
    """dm_LQR_6_2: four sources in a 6-dimensional stiffness space, so the weights that mix
    the target are unique: MLEMTRL finds the draw's weights, and plans the oracle's gain."""
    srcs = _sources("lqr", LQR62, LQR_SOURCES, tmp_path, fit="true")
    out = _train(
        "mlemtrl", "lqr", _target(LQR62, LQR_SOURCES, "realisable"), tmp_path, "m", 3000,
        sources=srcs,
    )  # fmt: skip
    s = out.summary
    assert np.abs(np.subtract(s["weights"], s["target"]["draw_weights"])).max() < 1e-5
    assert s["total_deviation_l1"] < 1e-6 and s["kl_best_proxy"] < 1e-12
    # it plays the oracle's gain from the first re-plans on (step 1 plans on uniform weights)
    assert abs(s["cumulative_regret"]) < 0.01
    assert abs(s["cumulative_cost_regret"]) < 0.01  # the same in the quadratic cost


def test_on_a_realisable_chain_mlemtrl_learns_faster_than_psrl(tmp_path):
    target = _target({"horizon": 100}, CHAIN_SOURCES, "realisable")
    regret = {"mlemtrl": 0.0, "psrl": 0.0}
    for seed in (1, 2):  # two novel tasks (slip 0.31 and 0.13), 3000 steps each
        srcs = _sources("chain", {"horizon": 100}, CHAIN_SOURCES, tmp_path, seed, fit="true")
        mlem = _train("mlemtrl", "chain", target, tmp_path, "m", 3000, seed, srcs).summary
        psrl = _train("psrl", "chain", target, tmp_path, "p", 3000, seed).summary
        regret["mlemtrl"] += mlem["cumulative_regret"]
        regret["psrl"] += psrl["cumulative_regret"]
        # one slip estimated from the data against 50 transition probabilities from scratch
        assert mlem["total_deviation_l1"] < 0.5 * psrl["total_deviation_l1"]
        assert mlem["value_gap"] <= mlem["e9_bound"]  # E.9 holds on the measured value gap
        assert "weights" not in psrl  # PSRL uses no sources
    assert regret["mlemtrl"] < 0.1 * regret["psrl"]  # measured: 88 against 12,422


def test_non_realisable_chain_meta_reaches_the_empirical_asymptote_mlemtrl_does_not(tmp_path):
    srcs = _sources("chain", {"horizon": 100}, CHAIN_SOURCES, tmp_path, fit="true")
    target = _target({"horizon": 100}, CHAIN_SOURCES, "non_realisable")
    mlem = _train("mlemtrl", "chain", target, tmp_path, "m", 10_000, sources=srcs).summary
    meta = _train(
        "meta_mlemtrl", "chain", target, tmp_path, "e", 10_000, sources=srcs, prior_p=0.5
    ).summary
    assert mlem["target"]["realisability_gap"] > 0.1 and not mlem["target"]["in_hull"]
    assert meta["cumulative_regret"] < 0.5 * mlem["cumulative_regret"]
    assert meta["meta_chose_mlem_fraction"] < 0.5


def test_meta_with_prior_one_is_mlemtrl(tmp_path):
    srcs = _sources("chain", {"horizon": 100}, CHAIN_SOURCES, tmp_path)
    target = _target({"horizon": 100}, CHAIN_SOURCES, "non_realisable")
    a = _train("mlemtrl", "chain", target, tmp_path, "a", 1500, sources=srcs)
    b = _train("meta_mlemtrl", "chain", target, tmp_path, "b", 1500, sources=srcs, prior_p=1.0)
    assert a.metrics == [m for m in b.metrics if m[1] != "q_mlem"]


def test_sources_that_are_not_the_targets_hull_are_refused(tmp_path):
    srcs = _sources("chain", {"horizon": 100}, CHAIN_SOURCES[::-1], tmp_path, fit="true")
    target = _target({"horizon": 100}, CHAIN_SOURCES, "realisable")
    with pytest.raises(ValueError, match="same order"):
        _train("mlemtrl", "chain", target, tmp_path, "m", 100, sources=srcs)
    with pytest.raises(ValueError, match="at least two source models"):
        _train("mlemtrl", "chain", target, tmp_path, "m", 100, sources=srcs[:1])


def test_the_oracles_episode_returns_are_the_same_seeds_episodes(tmp_path):
    from tram.agents.paper_e.models import model_class

    env = env_kinds()["chain"]
    task = env.resolve({"slip": 0.3, "horizon": 20})
    mc = model_class("chain", task, {})
    oracle = Oracle(lambda n: env.make_vec(task, n, 5, "state"), mc, 5, chunk=4)
    G = oracle.upto(6)
    assert len(G) == 8  # two chunks of 4
    vec = env.make_vec(task, 1, 5, "state")
    obs, _ = vec.reset(seed=5, options={"episode_start": 5})
    total = 0.0
    for _ in range(20):
        a, _ = mc.act(oracle.policy, obs)
        obs, r, *_ = vec.step(a)
        total += r[0]
    assert G[5] == total


def test_cartpoles_cost_regret_sees_what_its_saturated_reward_does_not(tmp_path):
    """Non-realisable CartPole: MLEMTRL balances as long as the oracle (reward regret 0) but
    with the proxy's gain, so its quadratic cost exceeds the oracle's on the same episodes."""
    sources = [
        {"length": 0.4, "masspole": 0.1},
        {"length": 0.6, "masspole": 0.2},
        {"length": 0.5, "masscart": 1.5},
    ]
    srcs = _sources("cartpole", {}, sources, tmp_path, fit="true")
    target = _target({}, sources, "non_realisable", min_gap=0.05)
    s = _train("mlemtrl", "cartpole", target, tmp_path, "m", 3000, 0, srcs).summary
    assert s["cumulative_regret"] == 0.0
    assert s["cumulative_cost_regret"] > 1.0
    assert (
        "cumulative_cost_regret"
        not in _train(
            "psrl", "chain", _target({}, CHAIN_SOURCES, "realisable"), tmp_path, "p", 200
        ).summary
    )  # tabular: rewards only


def test_replan_schedule_doubles_then_keeps_its_period():
    assert sorted(replan_steps(450, 100)) == [1, 2, 4, 8, 16, 32, 64, 100, 200, 300, 400]


@pytest.mark.parametrize(
    ("kind", "train", "match"),
    [
        ("mlemtrl", {"optimiser": "clarabel"}, "unknown train key"),
        ("mlemtrl", {"optimizer": "adam"}, "must be one of clarabel, slsqp"),
        ("meta_mlemtrl", {"prior_p": 1.5}, r"prior_p must be in \[0, 1\]"),
        ("psrl", {"gamma": 1.0}, r"gamma must be in \[0, 1\)"),
        ("model_fit", {"fit": "exact"}, "must be one of data, true"),
        ("psrl", {"replan_every": 0}, "replan_every must be >= 1"),
    ],
)
def test_bad_train_tables_name_the_key(kind, train, match):
    with pytest.raises(ValueError, match=match):
        agent_kinds()[kind].resolve({}, train)
