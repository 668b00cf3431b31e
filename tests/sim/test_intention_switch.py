"""Intention switching and acceleration noise of the simulated cars (Table 2's xi and sigma_a;
issue 9, calibration round 3), on hand-built states and against draws made by hand."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import IntersectionParams, IntersectionSim, rng
from tram.sim.paper_d import streams as d_streams
from tram.sim.paper_d.kind import resolve

# One physics substep per decision: one `step` is one substep of dt = 0.25 s.
ONE = {"n_cars": 2, "dt_decision": 0.25, "dt_physics": 0.25}


def _sim(prm: IntersectionParams, backend: str, cars: list[dict]) -> IntersectionSim:
    """One environment of `backend` holding a hand-built state; ego far and standing."""
    sim = IntersectionSim(prm, 1, seed=3, backend=backend)
    sim.reset_slots(np.array([0]), np.array([0]))  # episode key and pending draws
    s = sim.state
    s.ego_p[0], s.ego_v[0], s.stop_count[0], s.substep[0] = 40.0, 0.0, 0, 0
    for j in range(prm.n_cars):
        c = cars[j] if j < len(cars) else None
        s.alive[0, j] = c is not None
        if c is None:
            s.timer[0, j] = 1e9  # empty slot that never respawns
            continue
        s.p[0, j], s.v[0, j], s.yld[0, j] = c["p"], c["v"], c.get("yld", False)
        s.vdes[0, j], s.ab[0, j] = c.get("vdes", 5.0), 2.0
        s.overtaker[0, j], s.released[0, j] = c.get("overtaker", False), c.get("released", False)
    return sim


def _oracle_intention(sim: IntersectionSim) -> tuple[float, float]:
    """(take-way flag, yield flag) of the nearest car in the oracle's observation (D.11)."""
    _, oracle, mask, _, intention = sim.observe()
    assert mask[0, 0]
    assert intention[0, 0] == int(oracle[0, 7])
    return float(oracle[0, 6]), float(oracle[0, 7])


def test_a_yielder_flips_to_take_way_and_drives_on(backend):
    # standing at its line, v = 0: as a yielder it stays (v' = 0); as take way it starts on
    # the free road, a = a_max (1 - 0) = 0.73, v' = 0.1825
    cars = [{"p": 2.5, "v": 0.0, "yld": True}]
    stay = _sim(IntersectionParams(**ONE, intention_switch=0.0), backend, cars)
    stay.step(np.array([1]))
    assert stay.state.yld[0, 0] and stay.state.v[0, 0] == 0.0 and stay.state.p[0, 0] == 2.5
    assert _oracle_intention(stay) == (0.0, 1.0)

    flip = _sim(IntersectionParams(**ONE, intention_switch=1.0), backend, cars)
    flip.step(np.array([1]))
    s = flip.state
    assert not s.yld[0, 0]
    assert s.v[0, 0] == pytest.approx(0.73 * 0.25, rel=1e-12)
    assert s.p[0, 0] == pytest.approx(2.5 - 0.5 * 0.1825 * 0.25, rel=1e-12)
    assert _oracle_intention(flip) == (1.0, 0.0)  # the oracle sees the new intention
    # xi = 1 flips at every decision step: back to yield, and it brakes at its line again
    flip.step(np.array([1]))
    assert flip.state.yld[0, 0] and flip.state.v[0, 0] < 0.1825
    assert _oracle_intention(flip) == (0.0, 1.0)


@pytest.mark.parametrize(
    "car, flips",
    [
        ({"p": 20.0, "v": 5.0}, True),  # take way far out: can stop, becomes a yielder
        ({"p": 3.0, "v": 5.0}, False),  # 3 - 25 / 18 = 1.6 m < d0: it could not stop in time
        ({"p": -1.0, "v": 5.0}, False),  # in the conflict zone
        ({"p": -1.0, "v": 5.0, "yld": True}, False),  # past its line
        ({"p": 2.5, "v": 3.0, "yld": True}, True),  # a yielder may always drive on
        ({"p": 20.0, "v": 5.0, "overtaker": True}, False),
        ({"p": 20.0, "v": 0.0, "yld": True, "released": True}, False),
    ],
)
def test_which_cars_may_switch(car, flips, backend):
    over = car.get("overtaker", False)
    prm = IntersectionParams(
        **ONE,
        intention_switch=1.0,
        overtake=over,
        yield_release="stand_time" if car.get("released") else "ego_cleared",
    )
    sim = _sim(prm, backend, [car])
    sim.step(np.array([1]))
    assert sim.state.yld[0, 0] == (car.get("yld", False) != flips)


def test_switches_are_the_T_SWITCH_uniforms_below_xi(all_backends):
    # 300 random episodes, one decision step each: a car flips iff it may switch and its own
    # uniform (tag T_SWITCH, decision step, slot) is below xi; drawn here by the scalar code
    prm = IntersectionParams(n_cars=4, dt_decision=0.25, intention_switch=0.3)
    E = 300
    results = []
    for backend in all_backends:
        sim = IntersectionSim(prm, E, seed=11, backend=backend)
        sim.reset_slots(np.arange(E), np.arange(E))
        before = sim.state.copy()
        sim.step(np.zeros(E, dtype=np.int64))
        results.append(sim.state.yld.copy())
    b = before
    u = np.array(
        [
            [rng.uniform_scalar(int(b.ep_key[e]), d_streams.T_SWITCH, 0, j) for j in range(4)]
            for e in range(E)
        ]
    )
    may = b.alive & (b.p > 0) & (b.yld | (b.p - b.v**2 / 18.0 > 2.0))
    expect = b.yld ^ (may & (u < 0.3))
    kept = sim.state.gen == b.gen  # no respawn in the slot during the step
    assert 0.2 < (may & (u < 0.3)).sum() / may.sum() < 0.4
    for yld in results:
        np.testing.assert_array_equal(yld[kept], expect[kept])
    np.testing.assert_array_equal(results[0], results[-1])


def test_switching_leaves_the_other_draws_alone(backend):
    # same initial states, and the same trajectories wherever no car flipped
    E = 64
    sims = [
        IntersectionSim(
            IntersectionParams(intention_switch=x, dt_decision=0.25), E, seed=5, backend=backend
        )
        for x in (0.0, 0.5)
    ]
    for sim in sims:
        sim.reset_slots(np.arange(E), np.arange(E))
    for f in ("p", "v", "yld", "vdes", "ab", "ego_p", "pend_v", "pend_yld"):
        np.testing.assert_array_equal(getattr(sims[0].state, f), getattr(sims[1].state, f))
    for sim in sims:
        sim.step(np.ones(E, dtype=np.int64))
    same = (sims[0].state.yld == sims[1].state.yld).all(axis=1)
    assert 0 < same.sum() < E
    np.testing.assert_array_equal(sims[0].state.p[same], sims[1].state.p[same])


@pytest.mark.parametrize("sigma", [0.0, 0.5])
def test_acceleration_noise_is_held_over_the_decision_step(sigma, backend):
    # free road with v_des huge: a = a_max (1 - (v / v_des)^4) = a_max to 1e-20; two substeps
    # of 0.25 s per decision, both with the same noise sigma z (z: T_ACCEL, step 0, slot 0)
    prm = IntersectionParams(n_cars=2, dt_decision=0.5, dt_physics=0.25, accel_noise=sigma)
    sim = _sim(prm, backend, [{"p": 30.0, "v": 4.0, "vdes": 1e9}])
    z = rng.normal_pair_icdf_scalar(int(sim.state.ep_key[0]), d_streams.T_ACCEL, 0, 0)[0]
    sim.step(np.array([1]))
    a = 0.73 + sigma * z
    assert sim.state.v[0, 0] == pytest.approx(4.0 + 2 * 0.25 * a, rel=1e-12)
    assert sim.state.p[0, 0] == pytest.approx(30.0 - (2 * 0.25 * 4.0 + 0.5 * a * 0.25), rel=1e-12)
    if sigma:  # the next decision step draws a new noise
        z1 = rng.normal_pair_icdf_scalar(int(sim.state.ep_key[0]), d_streams.T_ACCEL, 1, 0)[0]
        v0 = sim.state.v[0, 0]
        sim.step(np.array([1]))
        assert sim.state.v[0, 0] == pytest.approx(v0 + 2 * 0.25 * (0.73 + sigma * z1), rel=1e-9)
        assert z1 != z


def test_defaults_keep_run_keys_and_new_values_enter_them():
    assert IntersectionParams().intention_switch == 0.0 and IntersectionParams().accel_noise == 0.0
    r = resolve({"n_cars": 4})
    assert "intention_switch" not in r and "accel_noise" not in r
    r = resolve({"n_cars": 4, "intention_switch": 0.05, "accel_noise": 0.1})
    assert r["intention_switch"] == 0.05 and r["accel_noise"] == 0.1
    assert IntersectionParams.from_dict(r).intention_switch == 0.05


@pytest.mark.parametrize(
    "kw", [{"intention_switch": -0.1}, {"intention_switch": 1.5}, {"accel_noise": -1.0}]
)
def test_out_of_range_values_are_refused(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        IntersectionParams(**kw)
