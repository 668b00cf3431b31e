"""The simulator rules made parameters by issue 9, on hand-built states (default backend).

Each test pins one rule to numbers worked out by hand, and checks that the rule's other values
(today's `paperD-easy` rules among them) behave differently where they should.
"""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import IntersectionParams, IntersectionSim, IntersectionVecEnv, Outcome
from tram.sim.paper_d.dynamics import car_accelerations
from tram.sim.paper_d.params import CLR_ALL_RULES, LEGACY_RULES

# One physics substep per decision: one `step` is one substep of dt = 0.25 s; the numbers below
# were worked out for the clr-all geometry and respawn (3.5 m zone, re-entry at p_lim).
ONE = {"n_cars": 2, "dt_decision": 0.25, "dt_physics": 0.25, **CLR_ALL_RULES}


def _prm(**kw) -> IntersectionParams:
    return IntersectionParams(**{**ONE, **kw})


def _sim(
    prm: IntersectionParams, ego_p: float, ego_v: float, cars: list[dict], stop_count: int = 0
) -> IntersectionSim:
    """A default-backend simulator of one environment holding a hand-built state."""
    sim = IntersectionSim(prm, 1, seed=3)
    sim.reset_slots(np.array([0]), np.array([0]))  # episode key and pending draws
    s = sim.state
    s.ego_p[0], s.ego_v[0], s.stop_count[0], s.substep[0] = ego_p, ego_v, stop_count, 0
    for j in range(prm.n_cars):
        c = cars[j] if j < len(cars) else None
        s.alive[0, j] = c is not None
        if c is None:
            s.timer[0, j] = 1e9  # empty slot that never respawns
            continue
        s.p[0, j], s.v[0, j], s.yld[0, j] = c["p"], c["v"], c.get("yld", False)
        s.vdes[0, j], s.ab[0, j], s.overtaker[0, j] = c.get("vdes", 5.0), c.get("ab", 2.0), False
        s.stand[0, j], s.released[0, j] = c.get("stand", 0), c.get("released", False)
    return sim


def _standing_yielder(p: float = 2.0, **kw) -> dict:
    # v = 0 and the stop-line term is negative: v' = max(0 + a dt, 0) = 0, p' = p exactly
    return {"p": p, "v": 0.0, "yld": True, **kw}


# --- yield release -----------------------------------------------------------------------------
def test_stand_time_yielder_moves_on_after_T_seconds():
    # T = 1 s = 4 substeps. The standstill counter reaches 4 after the 4th substep; the 5th
    # substep releases the car: free road from v = 0, a = a_max = 0.73, v' = 0.1825.
    prm = _prm(yield_release="stand_time", yield_release_time=1.0)
    sim = _sim(prm, ego_p=20.0, ego_v=0.0, cars=[_standing_yielder()])
    for k in range(4):
        sim.step(np.array([1]))
        assert sim.state.v[0, 0] == 0.0 and sim.state.stand[0, 0] == k + 1
        assert not sim.state.released[0, 0]
    sim.step(np.array([1]))
    s = sim.state
    assert s.released[0, 0] and s.stand[0, 0] == 0
    assert s.v[0, 0] == pytest.approx(0.73 * 0.25, rel=1e-12)
    # released is latched: it keeps driving through the zone and its intention reads take way
    for _ in range(8):
        sim.step(np.array([1]))
    assert sim.state.v[0, 0] > 1.0 and sim.state.p[0, 0] < 2.0
    *_, intention = sim.observe()
    assert intention[0, 0] == 0


def test_ego_cleared_rule_keeps_the_yielder_standing_while_ego_waits():
    prm = _prm(yield_release="ego_cleared", yield_release_time=1.0)
    sim = _sim(prm, ego_p=20.0, ego_v=0.0, cars=[_standing_yielder()])
    for _ in range(40):
        sim.step(np.array([1]))
    s = sim.state
    assert s.v[0, 0] == 0.0 and s.p[0, 0] == 2.0 and not s.released[0, 0]
    assert s.stand[0, 0] == 40
    *_, intention = sim.observe()
    assert intention[0, 0] == 1


@pytest.mark.parametrize(
    "ego_p, ego_v, released",
    [
        (20.0, 3.0, False),  # ego near (20 <= 30 m) and driving: the yielder waits
        (40.0, 3.0, True),  # ego farther than d = 30 m
        (20.0, 0.0, True),  # ego stands still
    ],
)
def test_ego_stopped_or_far_release(ego_p, ego_v, released):
    prm = _prm(yield_release="ego_stopped_or_far", yield_release_distance=30.0)
    sim = _sim(prm, ego_p=ego_p, ego_v=ego_v, cars=[_standing_yielder()])
    sim.step(np.array([1]))
    s = sim.state
    assert bool(s.released[0, 0]) is released
    assert s.v[0, 0] == (pytest.approx(0.73 * 0.25, rel=1e-12) if released else 0.0)


def test_ego_stopped_or_far_needs_a_standing_yielder():
    # a yielder still approaching its line (v = 3) is not released though ego is far away
    prm = _prm(yield_release="ego_stopped_or_far", yield_release_distance=30.0)
    sim = _sim(prm, ego_p=60.0, ego_v=3.0, cars=[{"p": 20.0, "v": 3.0, "yld": True}])
    sim.step(np.array([0]))
    assert not sim.state.released[0, 0] and sim.state.v[0, 0] < 3.0


# --- deadlock rule -------------------------------------------------------------------------------
MOVING = {"p": 30.0, "v": 5.0, "vdes": 5.0}  # a take-way car on free road at its desired speed
QUEUED = {"p": 8.0, "v": 0.0, "vdes": 5.0}  # take way, standing 2 m (= d0) behind a car at 2 m


@pytest.mark.parametrize(
    "cars, expected",
    [
        # a yielder waits at its line while another car drives: not "all at standstill"
        (
            [_standing_yielder(2.0), MOVING],
            {"any_yielder": "D", "near_yielder": "D", "all_standing": "S"},
        ),
        # a standing yielder far from its line (30 m) is alone in the lane
        ([_standing_yielder(30.0)], {"any_yielder": "D", "near_yielder": "S", "all_standing": "D"}),
        # a yielder at its line and a car queued behind it: every car stands and waits
        (
            [_standing_yielder(2.0), QUEUED],
            {"any_yielder": "D", "near_yielder": "D", "all_standing": "D"},
        ),
        # the traffic moves: a safe stop under every rule
        ([MOVING], {"any_yielder": "S", "near_yielder": "S", "all_standing": "S"}),
        # a released yielder does not wait for ego
        (
            [_standing_yielder(2.0, released=True), QUEUED],
            {"any_yielder": "S", "near_yielder": "S", "all_standing": "S"},
        ),
    ],
)
@pytest.mark.parametrize("rule", ["any_yielder", "near_yielder", "all_standing"])
def test_deadlock_rule_classifies_hand_built_stops(cars, expected, rule):
    # ego has stood T_stop - one substep; this substep completes T_stop (secs. 3.1, 4.2)
    prm = _prm(
        n_cars=2,
        deadlock_rule=rule,
        deadlock_distance=5.0,
        yield_release="stand_time",
        yield_release_time=30.0,
    )
    sim = _sim(prm, ego_p=3.0, ego_v=0.0, cars=cars, stop_count=prm.stop_substeps - 1)
    out, rew = sim.step(np.array([1]))
    want = Outcome.DEADLOCK if expected[rule] == "D" else Outcome.SAFE_STOP
    assert out[0] == want
    assert rew[0] == (prm.r_deadlock if want == Outcome.DEADLOCK else prm.r_safe_stop)


# --- respawn -------------------------------------------------------------------------------------
def _ready_slot(sim: IntersectionSim, j: int, v0: float, x: float = 0.0) -> None:
    s = sim.state
    s.alive[0, j], s.timer[0, j], s.pend_v[0, j], s.pend_p[0, j] = False, 0.0, v0, x


@pytest.mark.parametrize(
    "gap, last, spawns",
    [
        ("safe", 41.5, False),  # 50 - (41.5 + 4) = 4.5 < 2 + 2 * 1.5 = 5
        ("d0", 41.5, True),  # 4.5 >= d0 = 2
        ("d0", 44.5, False),  # 1.5 < 2
        ("none", 44.5, True),  # 1.5 >= 0
        ("none", 46.5, False),  # -0.5: the cars would overlap
    ],
)
def test_respawn_gap(gap, last, spawns):
    sim = _sim(_prm(respawn_gap=gap), ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(last)])
    _ready_slot(sim, 1, v0=2.0)
    sim.step(np.array([1]))
    assert bool(sim.state.alive[0, 1]) is spawns
    if spawns:
        assert sim.state.p[0, 1] == 50.0 and sim.state.v[0, 1] == 2.0


@pytest.mark.parametrize("queue, spawned", [("first", []), ("any", [2])])
def test_respawn_queue(queue, spawned):
    # last car at 40: gap 50 - 44 = 6. Slot 1 (v0 = 7) needs 2 + 10.5 = 12.5: no room;
    # slot 2 (v0 = 2) needs 5: room. "first" waits for slot 1, "any" lets slot 2 in.
    sim = _sim(
        _prm(n_cars=3, respawn_queue=queue), ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(40.0)]
    )
    _ready_slot(sim, 1, v0=7.0)
    _ready_slot(sim, 2, v0=2.0)
    sim.step(np.array([1]))
    assert [j for j in (1, 2) if sim.state.alive[0, j]] == spawned


@pytest.mark.parametrize("behind, spawns", [(45.0, True), (30.0, False)])
def test_respawn_at_a_new_initial_position(behind, spawns):
    # "uniform": the new car enters at its pre-drawn p_n^0 = 25 m. The car ahead stands at
    # 10 m (gap 25 - 14 = 11 >= 2 + 3 * 1.5); a car behind at 45 m keeps 45 - 29 = 16 >= 2 + 0;
    # one at 30 m would be 1 m behind the new car's rear: no room.
    prm = _prm(n_cars=3, respawn_position="uniform")
    sim = _sim(
        prm, ego_p=60.0, ego_v=0.0, cars=[_standing_yielder(10.0), _standing_yielder(behind)]
    )
    _ready_slot(sim, 2, v0=3.0, x=25.0)
    sim.step(np.array([1]))
    s = sim.state
    assert bool(s.alive[0, 2]) is spawns
    if spawns:
        assert s.p[0, 2] == 25.0 and s.v[0, 2] == 3.0
    # at p_lim (today's rule) the same slot enters at 50 m only if the last car is far enough
    sim = _sim(
        _prm(n_cars=3),
        ego_p=60.0,
        ego_v=0.0,
        cars=[_standing_yielder(10.0), _standing_yielder(behind)],
    )
    _ready_slot(sim, 2, v0=3.0, x=25.0)
    sim.step(np.array([1]))
    assert bool(sim.state.alive[0, 2]) is (behind <= 50.0 - 4.0 - 6.5)


def test_respawn_entry_positions_are_drawn_in_the_spawn_range():
    prm = IntersectionParams(respawn_position="uniform")
    sim = IntersectionSim(prm, 256, seed=1)
    sim.reset_slots(np.arange(256), np.arange(256))
    x = sim.state.pend_p
    assert (x >= prm.p_spawn_min).all() and (x <= prm.p_lim).all()
    assert x.std() > 5.0  # not a constant
    again = IntersectionSim(prm, 256, seed=1)
    again.reset_slots(np.arange(256), np.arange(256))
    np.testing.assert_array_equal(again.state.pend_p, x)


# --- braking floor, ego start, p_yield -----------------------------------------------------------
def test_braking_floor_b_max():
    # a take-way car at 5 m/s 1 m behind a standing car: the IDM asks for far more than 9 m/s^2
    cars = [{"p": 2.0, "v": 0.0, "yld": True}, {"p": 7.0, "v": 5.0, "vdes": 5.0}]
    floor = _prm()
    free = _prm(b_max=1e9)
    a_floor = car_accelerations(_sim(floor, 40.0, 5.0, cars).state, np.array([False]), floor)
    a_free = car_accelerations(_sim(free, 40.0, 5.0, cars).state, np.array([False]), free)
    assert a_floor[0, 1] == -9.0
    d_star = 2.0 + 5.0 * 1.5 + 5.0 * 5.0 / (2.0 * np.sqrt(0.73 * 2.0))
    assert a_free[0, 1] == pytest.approx(-0.73 * (d_star / 1.0) ** 2, rel=1e-12)


def test_ego_start_clip():
    E = 512
    clip = IntersectionSim(IntersectionParams(), E, seed=0)
    bare = IntersectionSim(IntersectionParams(ego_start_min=0.0, ego_start_max=1e3), E, seed=0)
    for sim in (clip, bare):
        sim.reset_slots(np.arange(E), np.arange(E))
    e_clip, e_bare = clip.state.ego_p, bare.state.ego_p
    assert e_clip.min() >= 10.0 and e_clip.max() <= 80.0
    assert e_bare.min() < 10.0 and e_bare.max() > 80.0  # tti from 10/7 s to 50/2 s
    np.testing.assert_array_equal(np.clip(e_bare, 10.0, 80.0), e_clip)


@pytest.mark.parametrize("p_yield", [0.0, 0.25, 1.0])
def test_p_yield_is_the_share_of_yielding_cars(p_yield):
    E = 2000
    sim = IntersectionSim(IntersectionParams(p_yield=p_yield), E, seed=0)
    sim.reset_slots(np.arange(E), np.arange(E))
    share = sim.state.yld.mean()
    assert share == pytest.approx(p_yield, abs=0.02)


# --- observation "true" ---------------------------------------------------------------------------
def test_true_observation_is_the_oracle_state_without_intentions(backend):
    E, N = 32, 4
    env = IntersectionVecEnv(
        IntersectionParams(yield_release="stand_time"),
        E,
        seed=2,
        observation="true",
        backend=backend,
    )
    obs, info = env.reset()
    for _ in range(6):
        assert obs.shape == (E, 4 + 2 * N)
        o = info["oracle_obs"]
        np.testing.assert_array_equal(obs[:, :4], o[:, :4])
        cars, ocars = obs[:, 4:].reshape(E, N, 2), o[:, 4:].reshape(E, N, 4)
        np.testing.assert_array_equal(cars, ocars[:, :, :2])  # same slots, true p and v
        for i in range(E):  # nearest (true distance) first
            assert (np.diff(cars[i, info["car_mask"][i], 0]) >= 0).all()
        obs, _, _, _, info = env.step(np.zeros(E, int))


# --- resolved configs keep the run keys of the rules before issue 9 ----------------------------
#: The resolved params of `paperD-4cars` before issue 9 (commit 31125a4): what run keys hash.
BEFORE_ISSUE_9 = {
    "dt_decision": 2.0,
    "dt_physics": 0.25,
    "time_limit": 60.0,
    "n_cars": 4,
    "n_obs_cars": 4,
    "p_lim": 50.0,
    "p_spawn_min": 10.0,
    "v0_min": 2.0,
    "v0_max": 7.0,
    "v_desired_min": 2.0,
    "v_desired_max": 7.0,
    "alpha_b_min": 0.5,
    "alpha_b_max": 4.0,
    "p_yield": 0.5,
    "respawn_delay_min": 0.0,
    "respawn_delay_max": 4.0,
    "yield_release": "ego_cleared",
    "overtake": False,
    "a_max": 0.73,
    "delta": 4.0,
    "d0": 2.0,
    "T_gap": 1.5,
    "car_length": 4.0,
    "b_max": 9.0,
    "gap_eps": 0.1,
    "ego_v0": 5.0,
    "ego_v_desired": 5.0,
    "ego_alpha_b": 2.0,
    "ego_start_min": 10.0,
    "ego_start_max": 80.0,
    "lane_width": 3.5,
    "goal_distance": 10.0,
    "T_stop": 10.0,
    "v_stop": 0.1,
    "sigma_p": 2.0,
    "sigma_v": 1.0,
    "r_goal": 8.0,
    "r_collision": -10.0,
    "r_safe_stop": 0.4,
    "r_deadlock": -0.6,
    "r_step": -0.01,
}


def test_paperD_easy_resolves_to_the_config_before_issue_9():
    from tram.config import load_experiments
    from tram.sim.paper_d.kind import resolve

    easy = load_experiments("experiments.toml").scenarios["paperD-easy"]
    assert resolve(easy.params) == BEFORE_ISSUE_9
    # and that config, read back, is today's rules whatever the new defaults are
    back = IntersectionParams.from_dict(BEFORE_ISSUE_9)
    assert {k: getattr(back, k) for k in LEGACY_RULES} == LEGACY_RULES
    assert back == IntersectionParams(**{**BEFORE_ISSUE_9, **LEGACY_RULES})


def test_new_rules_enter_the_resolved_config():
    from tram.sim.paper_d.kind import resolve

    r = resolve({"n_cars": 4, "deadlock_rule": "near_yielder", "respawn_gap": "d0"})
    assert r["deadlock_rule"] == "near_yielder" and r["respawn_gap"] == "d0"
    assert IntersectionParams.from_dict(r).deadlock_rule == "near_yielder"
    # scenario params that name a few keys take the defaults for the rest
    assert IntersectionParams.from_dict({"n_cars": 2}) == IntersectionParams(n_cars=2)


def test_the_defaults_are_round_5s_choice_and_the_old_rules_keep_their_names():
    """Round 5 chose candidate w35y12 (a constant flow, one car in eight yields); the rules of
    rounds 1-4 stay reachable as scenario paperD-clr-all, with the run keys they had."""
    from tram.config import load_experiments
    from tram.sim.paper_d.kind import resolve
    from tram.sim.paper_d.params import CLR_ALL_RULES

    scen = load_experiments("experiments.toml").scenarios
    assert resolve(scen["cal-w35y12-4cars"].params) == resolve({"n_cars": 4})
    assert resolve(scen["paperD-4cars"].params) == resolve({"n_cars": 4})
    clr = resolve(scen["paperD-clr-all"].params)
    assert clr == resolve({"n_cars": 4, **CLR_ALL_RULES})
    assert IntersectionParams.from_dict(clr) == IntersectionParams(n_cars=4, **CLR_ALL_RULES)
    # the round-4 calibration scenario named for these rules resolves to them too (same keys)
    assert resolve(scen["cal-clr-all-4cars"].params) == clr
    d = IntersectionParams()
    assert (d.p_yield, d.respawn_delay_max, d.respawn_position) == (0.125, 0.0, "uniform")
    assert (d.respawn_queue, d.respawn_gap, d.lane_width) == ("any", "d0", 3.5)
