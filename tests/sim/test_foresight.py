"""The foresight and pessimist bounds (tram/sim/paper_d/foresight.py): hand-built conflicts decide
as the definitions say, neither bound ever collides under deterministic rules, and the
episodes they play are the ones every agent meets at that seed."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim.paper_d.core import IntersectionSim
from tram.sim.paper_d.foresight import (
    FORESIGHT,
    PESSIMIST,
    TAKE_WAY,
    YIELD,
    bound_actions,
    drives_on_to_goal,
    outcome_shares,
    play,
)
from tram.sim.paper_d.outcomes import Outcome
from tram.sim.paper_d.params import IntersectionParams
from tram.sim.paper_d.state import SimState

ONE = IntersectionParams(n_cars=1)


def _conflict(yielder: list[bool], car_p: float = 20.0) -> SimState:
    """Ego 20 m before the zone at 5 m/s; one car per env at `car_p` m, 5 m/s, desired 5 m/s:
    at car_p = 20 both arrive together if they keep their speed."""
    E = len(yielder)
    s = SimState.empty(E, 1)
    s.ego_p[:] = 20.0
    s.ego_v[:] = 5.0
    s.alive[:] = True
    s.p[:] = car_p
    s.v[:] = 5.0
    s.vdes[:] = 5.0
    s.ab[:] = 2.0
    s.yld[:, 0] = yielder
    s.pend_delay[:] = 1e6  # a passed car does not come back within the lookahead
    return s


def test_a_take_way_car_arriving_with_ego_makes_both_bounds_yield():
    s = _conflict([False])
    assert bound_actions(s, ONE, FORESIGHT, 30).tolist() == [YIELD]
    assert bound_actions(s, ONE, PESSIMIST, 30).tolist() == [YIELD]


def test_a_yielder_arriving_with_ego_lets_foresight_go_but_not_the_pessimist():
    s = _conflict([True])
    assert bound_actions(s, ONE, FORESIGHT, 30).tolist() == [TAKE_WAY]
    assert bound_actions(s, ONE, PESSIMIST, 30).tolist() == [YIELD]  # it cannot see "yield"


def test_a_car_far_behind_ego_lets_both_go():
    s = _conflict([False], car_p=48.0)  # arrives 9.6 s after ego reached the zone at t = 4 s
    assert bound_actions(s, ONE, FORESIGHT, 30).tolist() == [TAKE_WAY]
    assert bound_actions(s, ONE, PESSIMIST, 30).tolist() == [TAKE_WAY]


def test_the_lookahead_leaves_the_state_as_it_was():
    s = _conflict([False, True])
    before = {k: v.copy() for k, v in s.as_dict().items()}
    drives_on_to_goal(s, ONE, assume_take_way=True, horizon=30)
    assert all(np.array_equal(before[k], v) for k, v in s.as_dict().items())


def test_a_horizon_too_short_to_reach_the_goal_is_no_goal():
    s = _conflict([False], car_p=48.0)
    assert drives_on_to_goal(s, ONE, assume_take_way=False, horizon=30).tolist() == [True]
    assert drives_on_to_goal(s, ONE, assume_take_way=False, horizon=1).tolist() == [False]


@pytest.mark.parametrize("n_cars", [1, 4])
def test_neither_bound_collides_and_foresight_reaches_the_goal_at_least_as_often(n_cars):
    prm = IntersectionParams(n_cars=n_cars)
    fore = play(prm, FORESIGHT, 120, seed=3)
    pess = play(prm, PESSIMIST, 120, seed=3)
    for out in (fore, pess):
        assert out.shape == (120,) and (out != Outcome.NONE).all()
        assert not (out == Outcome.COLLISION).any()
    assert (fore == Outcome.GOAL).sum() >= (pess == Outcome.GOAL).sum()
    # the pessimist waits for yielders that wait for it: it loses goals to deadlocks
    assert (pess == Outcome.DEADLOCK).sum() > 0


def test_always_take_way_on_the_same_episodes_collides_where_foresight_does_not():
    prm = IntersectionParams(n_cars=4)
    sim = IntersectionSim(prm, 120, seed=3, observation="oracle", backend="numpy")
    sim.reset_slots(np.arange(120), np.arange(120))
    first = np.zeros(120, dtype=np.int8)
    for _ in range(31):
        out, _ = sim.step(np.full(120, TAKE_WAY))
        first = np.where(first == 0, out, first)
    assert (first == Outcome.COLLISION).sum() >= 20  # the conflict spawning works
    assert not (play(prm, FORESIGHT, 120, seed=3) == Outcome.COLLISION).any()


def test_play_is_a_function_of_seed_and_episode():
    a = play(ONE, PESSIMIST, 40, seed=5)
    assert np.array_equal(a, play(ONE, PESSIMIST, 40, seed=5))
    assert np.array_equal(a[:10], play(ONE, PESSIMIST, 10, seed=5))  # episodes 0-9 alike


def test_outcome_shares_are_percentages_of_the_played_episodes():
    out = np.array([Outcome.GOAL, Outcome.GOAL, Outcome.SAFE_STOP, Outcome.DEADLOCK], np.int8)
    shares = outcome_shares(out)
    assert shares == {
        "goal": 50.0,
        "collision": 0.0,
        "safe_stop": 25.0,
        "deadlock": 25.0,
        "timeout": 0.0,
    }


def test_unknown_policy_and_empty_play_are_refused():
    with pytest.raises(ValueError, match="policy must be one of"):
        bound_actions(_conflict([False]), ONE, "psychic", 5)
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        play(ONE, FORESIGHT, 0)
