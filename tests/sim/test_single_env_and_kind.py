"""The single-environment wrapper's info and flags, observation helpers, and the Paper D env
kind's input scaler, against values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from tram.sim import IntersectionEnv, IntersectionParams, Outcome
from tram.sim.layout import split_observation
from tram.sim.paper_d import kind as paper_d
from tram.sim.paper_d.observation import layout_for_mode

FAST = {"n_cars": 1, "time_limit": 4.0}  # two decisions of 2 s, then a timeout


def test_single_env_info_after_one_step():
    env = IntersectionEnv(IntersectionParams(**FAST), seed=5)
    obs, info = env.reset()
    assert info["episode_index"] == 0 and info["episode_steps"] == 0
    assert info["episode_time"] == 0.0 and info["episode_return"] == 0.0
    obs, reward, term, trunc, info = env.step(1)
    assert (term, trunc) == (False, False) and reward == -0.01
    assert info["outcome"] == 0 and info["outcome_label"] == "none"
    assert info["episode_time"] == 2.0 and info["episode_steps"] == 1
    assert info["episode_return"] == -0.01 and info["episode_index"] == 0
    assert info["car_mask"].shape == (4,) and info["car_id"].shape == (4,)
    assert obs[1] == pytest.approx(info["oracle_obs"][1])  # ego p_int is exact in both


def test_single_env_timeout_is_truncation_and_ends_the_episode():
    env = IntersectionEnv(IntersectionParams(**FAST), seed=5)
    env.reset()
    env.step(1)
    _, reward, term, trunc, info = env.step(1)  # always yield: no collision, 4 s limit
    assert (term, trunc) == (False, True) and reward == -0.01  # a timeout earns the step reward
    assert info["outcome"] == Outcome.TIMEOUT and info["outcome_label"] == "timeout"
    assert info["episode_time"] == 4.0 and info["episode_return"] == pytest.approx(-0.02)
    with pytest.raises(RuntimeError, match="episode finished"):
        env.step(1)
    env.reset()  # the next episode of the counter
    assert env.step(1)[4]["episode_index"] == 1


def test_single_env_episode_index_option_and_seed():
    env = IntersectionEnv(IntersectionParams(**FAST), seed=5)
    _, info = env.reset(options={"episode_index": 7})
    assert info["episode_index"] == 7
    assert env.reset()[1]["episode_index"] == 8
    _, info = env.reset(seed=9)  # a seed restarts the counter
    assert info["episode_index"] == 0 and env.sim.seed == 9


def test_single_env_passes_its_backend_on():
    assert IntersectionEnv(IntersectionParams(**FAST), backend="numpy").sim.backend == "numpy"


@pytest.mark.parametrize("lead", [(), (3,), (2, 3)])
def test_split_observation_keeps_any_leading_axes(lead):
    layout = layout_for_mode("observed", 3)
    obs = np.arange(np.prod(lead, dtype=int) * layout.dim, dtype=np.float32).reshape(
        *lead, layout.dim
    )
    ego, cars = split_observation(obs, layout)
    assert ego.shape == (*lead, 4) and cars.shape == (*lead, 3, 2)
    flat = obs.reshape(-1, layout.dim)
    np.testing.assert_array_equal(cars.reshape(-1, 3, 2)[:, 1], flat[:, 6:8])  # second car slot
    np.testing.assert_array_equal(ego.reshape(-1, 4), flat[:, :4])


def test_layout_index_names_the_flat_position():
    layout = layout_for_mode("oracle", 2)
    assert layout.index("v_ego") == 2
    assert layout.index("car1_zeta_yd") == 4 + 4 + 3
    assert layout.feature_names[layout.index("car0_p")] == "car0_p"


def test_paper_d_scaler_ranges_by_hand():
    # defaults: ego_start_max 80, lane 3.5, goal 10 -> p_goal 93.5; p_int 80; v_ego 5; t_stop 10;
    # cars: p_lim 50, max(v_desired_max, v0_max) = 7; intentions stay as they are (1.0)
    oracle = paper_d.scaler(None, layout_for_mode("oracle", 3))
    assert oracle.ego_scale == (93.5, 80.0, 5.0, 10.0)
    assert oracle.car_scale == (50.0, 7.0, 1.0, 1.0) and oracle.n_cars == 3
    prm = {"ego_v0": 6.0, "v0_max": 9.0, "p_lim": 60.0, "ego_start_max": 70.0}
    observed = paper_d.scaler(prm, layout_for_mode("observed", 4))
    assert observed.ego_scale == (83.5, 70.0, 6.0, 10.0)
    assert observed.car_scale == (60.0, 9.0) and observed.n_cars == 4
    x = observed(np.array([[83.5, 35.0, 3.0, 5.0, 30.0, 4.5] + [-1.0] * 6], np.float32))
    np.testing.assert_allclose(x[0, :6], [1.0, 0.5, 0.5, 0.5, 0.5, 0.5], rtol=1e-6)
    assert (x[0, 6:] == -1.0).all()  # absent cars stay -1


def test_paper_d_kind_builds_envs_and_layouts_from_params():
    env = paper_d.make_vec({"n_cars": 2, "n_obs_cars": 3}, num_envs=5, seed=7, observation="oracle")
    assert env.num_envs == 5 and env.params.n_cars == 2 and env.sim.seed == 7
    assert env.layout.n_cars == 3 and env.layout.car_features == 4
    layout = paper_d.layout({"n_obs_cars": 6}, "observed")
    assert (layout.n_cars, layout.car_features) == (6, 2)
    ood = paper_d.PAPER_D.eval_overrides["ood_speed"]
    assert ood.apply({"n_cars": 2}, 12.0) == {
        "n_cars": 2,
        "v_desired_min": 12.0,
        "v_desired_max": 12.0,
    }
    assert paper_d.resolve({"n_cars": 2})["n_cars"] == 2
