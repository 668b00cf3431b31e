"""IntersectionParams refuses every invalid combination with a message naming the field, and
accepts the boundary values (Table 2 ranges may be points)."""

from __future__ import annotations

import pytest

from tram.sim import IntersectionParams
from tram.sim.paper_d.params import physics_substeps


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"dt_physics": 0.0}, "dt_decision must be a positive integer multiple of dt_phys"),
        ({"dt_physics": -0.25}, "dt_decision must be a positive integer multiple"),
        ({"dt_physics": 0.3}, "dt_decision must be a positive integer multiple"),
        # ratio 0.5 rounds to 0 substeps
        ({"dt_physics": 4.0}, "dt_decision must be a positive integer multiple"),
        ({"n_cars": 0}, r"need 1 <= n_cars <= n_obs_cars"),
        ({"n_cars": 5, "n_obs_cars": 4}, r"need 1 <= n_cars <= n_obs_cars"),
        ({"n_cars": 16, "n_obs_cars": 16, "p_lim": 500.0}, r"n_cars must be <= 15 \(car ids"),
        ({"v0_min": 7.5}, "v0_min must be <= v0_max"),
        ({"v_desired_min": 8.0}, "v_desired_min must be <= v_desired_max"),
        ({"alpha_b_min": 4.5}, "alpha_b_min must be <= alpha_b_max"),
        ({"respawn_delay_min": 5.0}, "respawn_delay_min must be <= respawn_delay_max"),
        ({"ego_start_min": 90.0}, "ego_start_min must be <= ego_start_max"),
        ({"p_spawn_min": 60.0}, "p_spawn_min must be <= p_lim"),
        ({"v_desired_min": 0.0}, "desired speeds must be positive"),
        ({"ego_v_desired": 0.0}, "desired speeds must be positive"),
        # 4 cars need 3 gaps of car_length + d0 = 6 m: 17.9 m is too short
        (
            {"p_lim": 27.9, "p_spawn_min": 10.0},
            "p_lim - p_spawn_min too short for n_cars with gap car_length [+] d0",
        ),
        (
            {"yield_release": "sometimes"},
            "yield_release must be one of ego_cleared, .*got 'sometimes'",
        ),
        ({"deadlock_rule": "x"}, "deadlock_rule must be one of any_yielder, near_yielder"),
        ({"respawn_gap": "x"}, "respawn_gap must be one of safe, d0, none, got 'x'"),
        ({"respawn_queue": "x"}, "respawn_queue must be one of first, any"),
        ({"respawn_position": "x"}, "respawn_position must be one of"),
        ({"yield_release_time": -1.0}, "yield_release_time must be >= 0"),
        ({"yield_release_distance": -1.0}, "yield_release_distance must be >= 0"),
        ({"deadlock_distance": -0.5}, "deadlock_distance must be >= 0"),
        ({"b_max": 0.0}, r"b_max must be positive \(a very large value disables the floor\)"),
        ({"p_yield": 1.5}, r"p_yield must be in \[0, 1\]"),
        ({"p_yield": -0.1}, r"p_yield must be in \[0, 1\]"),
    ],
)
def test_invalid_params_are_refused_naming_the_field(overrides, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        IntersectionParams(**overrides)


@pytest.mark.parametrize(
    "overrides",
    [
        {"n_cars": 1},
        {"n_cars": 15, "n_obs_cars": 15, "p_lim": 500.0},
        {
            "v0_min": 7.0,
            "v_desired_min": 7.0,
            "alpha_b_min": 4.0,
            "respawn_delay_min": 4.0,
            "respawn_delay_max": 4.0,
        },
        {"p_lim": 28.0, "p_spawn_min": 10.0},  # exactly 3 gaps of 6 m
        {"p_spawn_min": 50.0, "n_cars": 1},
        {"yield_release_time": 0.0, "yield_release_distance": 0.0, "deadlock_distance": 0.0},
        {"p_yield": 0.0},
        {"p_yield": 1.0},
        {"b_max": 0.5},
        {"dt_decision": 0.25, "dt_physics": 0.25},
    ],
)
def test_boundary_values_are_accepted(overrides):
    prm = IntersectionParams(**overrides)
    assert all(getattr(prm, k) == v for k, v in overrides.items())


def test_physics_substeps_by_hand():
    assert physics_substeps(2.0, 0.25) == 8
    assert physics_substeps(0.25, 0.25) == 1
    assert physics_substeps(1.0, 1.0 / 3.0) == 3  # float ratio 3.0000000000000004 is accepted
    for bad in ((2.0, 0.0), (2.0, -1.0), (2.0, 0.3), (0.1, 0.25)):
        with pytest.raises(ValueError):
            physics_substeps(*bad)


def test_derived_quantities_by_hand():
    prm = IntersectionParams()
    assert prm.n_substeps == 8
    assert prm.zone_exit == -(3.5 + 4.0)
    assert prm.stop_substeps == 40  # T_stop 10 s / 0.25 s
    assert prm.limit_substeps == 240  # 60 s
    assert IntersectionParams(time_limit=61.0).limit_substeps == 248  # rounded up to a decision
    assert IntersectionParams(respawn_gap="safe").respawn_gap_terms == (2.0, 1.5)
    assert IntersectionParams(respawn_gap="d0").respawn_gap_terms == (2.0, 0.0)
    assert IntersectionParams(respawn_gap="none").respawn_gap_terms == (0.0, 0.0)
    assert IntersectionParams(yield_release_time=3.0).release_substeps == 12


def test_replace_changes_only_the_named_fields_and_validates():
    prm = IntersectionParams(n_cars=2)
    new = prm.replace(p_lim=60.0)
    assert new.p_lim == 60.0 and new.n_cars == 2 and prm.p_lim == 50.0
    assert new == IntersectionParams(n_cars=2, p_lim=60.0)
    with pytest.raises(ValueError, match="unknown IntersectionParams key 'nope'"):
        prm.replace(nope=1)
    with pytest.raises(ValueError, match="p_yield must be in"):
        prm.replace(p_yield=2.0)
