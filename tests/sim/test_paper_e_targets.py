"""Paper E's target tasks: drawn by seed inside or outside the sources' hull, as the LP says."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim.convex import realisability_gap
from tram.sim.paper_e.kind import CARTPOLE, CHAIN, LQR, task_params
from tram.sim.paper_e.targets import FAMILIES, draw_target

CHAIN_SOURCES = [{"slip": 0.01}, {"slip": 0.2}, {"slip": 0.5}]
LQR_SOURCES = [{"task_seed": 100 + i} for i in range(4)]
CARTPOLE_SOURCES = [
    {"length": 0.4, "masspole": 0.1},
    {"length": 0.6, "masspole": 0.2},
    {"length": 0.5, "masscart": 1.5},
]
CASES = [
    (CHAIN, {"horizon": 100}, CHAIN_SOURCES),
    (LQR, {}, LQR_SOURCES),
    (LQR, {"n_bodies": 6, "n_actuators": 2}, LQR_SOURCES),
    (CARTPOLE, {}, CARTPOLE_SOURCES),
]


def _params(kind, base, sources, setting, **target):
    return kind.resolve({**base, "target": {"setting": setting, "sources": sources, **target}})


@pytest.mark.parametrize(("kind", "base", "sources"), CASES)
def test_realisable_targets_are_the_drawn_mixture_and_non_realisable_ones_lie_outside(
    kind, base, sources
):
    fam = FAMILIES[kind.name]
    real = _params(kind, base, sources, "realisable")
    outside = _params(kind, base, sources, "non_realisable", min_gap=0.005)
    X = np.stack(
        [fam.model_vector(fam.params_type.from_dict(s)) for s in real["target"]["sources"]]
    )
    for seed in range(4):
        task, info = draw_target(kind.name, real, seed)
        y = fam.model_vector(fam.params_type.from_dict(task))
        w = np.asarray(info["draw_weights"])
        assert w.min() >= 0 and w.sum() == pytest.approx(1.0)
        if kind.name != "cartpole":  # linear in its parameters: the draw is in the hull
            assert info["in_hull"] and info["realisability_gap"] < 1e-9
            assert np.abs(w @ X - y).max() < 1e-12
        else:  # the linearisation is not linear in the constants: close, reported
            assert info["realisability_gap"] < 0.05
        task, info = draw_target(kind.name, outside, seed)
        y = fam.model_vector(fam.params_type.from_dict(task))
        assert not info["in_hull"]
        assert info["realisability_gap"] >= 0.005
        assert realisability_gap(y, X)[0] == pytest.approx(info["realisability_gap"])


def test_a_target_is_a_function_of_its_seed_and_seeds_differ():
    p = _params(CHAIN, {"horizon": 100}, CHAIN_SOURCES, "non_realisable")
    a, b = draw_target("chain", p, 3), draw_target("chain", p, 3)
    assert a == b
    assert draw_target("chain", p, 4)[0]["slips"] != a[0]["slips"]
    # the env made from the scenario runs the drawn task
    vec = CHAIN.make_vec(p, 2, 3, "state")
    assert list(vec.params.slips) == a[0]["slips"]
    assert task_params("chain", p, 3) == a[0]


def test_bad_targets_are_refused_with_the_fix():
    with pytest.raises(ValueError, match="setting must be one of"):
        _params(CHAIN, {}, CHAIN_SOURCES, "inside")
    with pytest.raises(ValueError, match="at least two source"):
        _params(CHAIN, {}, CHAIN_SOURCES[:1], "realisable")
    with pytest.raises(ValueError, match="unknown target key"):
        _params(CHAIN, {}, CHAIN_SOURCES, "realisable", gap=1)
    with pytest.raises(ValueError, match="unknown ChainParams key"):
        _params(CHAIN, {}, [{"slipp": 0.1}, {"slip": 0.2}], "realisable")
    impossible = _params(CHAIN, {}, CHAIN_SOURCES, "non_realisable", min_gap=99.0, max_tries=5)
    with pytest.raises(ValueError, match="lower target.min_gap"):
        draw_target("chain", impossible, 0)


def test_per_state_slips_give_the_chain_model_and_the_simulator_its_slips():
    from tram.sim.paper_e.chain import ChainParams, chain_model

    p = ChainParams(slips=(0.0, 0.5, 0.0, 0.0, 0.0))
    P, _ = chain_model(p)
    assert P[1, 0, 2] == 0.5 and P[1, 0, 0] == 0.5 and P[0, 0, 1] == 1.0
    assert np.allclose(P.sum(axis=-1), 1.0)
    with pytest.raises(ValueError, match="slips needs 5 values"):
        ChainParams(slips=(0.1, 0.2))
    # with no slip in state 0, forward from state 0 always reaches state 1
    vec = CHAIN.make_vec(p.to_dict(), 64, 0, "state")
    vec.reset(seed=0)
    _, _, _, _, info = vec.step(np.zeros(64, np.int64))
    assert (info["final_obs"].argmax(axis=1) == 1).all()


def test_cartpole_linearisation_is_the_jacobian_of_the_step():
    from tram.sim.paper_e.cartpole import CartPoleParams, dynamics, linearize

    p = CartPoleParams(length=0.7, masspole=0.2, masscart=1.3)
    A, B = linearize(p)
    eps = 1e-6
    J = np.zeros((4, 5))
    for i in range(5):
        d = np.zeros(5)
        d[i] = eps

        def step(v):
            state = tuple(np.array([x]) for x in v[:4])
            return np.array(dynamics(p, state, np.array([v[4] * p.force_mag]))).ravel()

        J[:, i] = (step(d) - step(-d)) / (2 * eps)
    assert np.abs(J - np.hstack([A, B])).max() < 1e-9
