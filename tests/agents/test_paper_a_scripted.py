"""Paper A's scripted baselines read the A.5 observation by name and decide as stated."""

from __future__ import annotations

import numpy as np

from tram.agents.paper_a.scripted import STOP, KeepSpeed, TimeGap
from tram.contract.envs import env_kinds


def _obs(layout, v_ego, cars):
    """One observation: ego's speed (m/s), cars as (ego's distance to the car's crossing, the
    car's distance to go, its speed) in metres and m/s; the other slots absent (-1)."""
    o = np.full(layout.dim, -1.0)
    o[: layout.ego_dim] = 0.0
    o[layout.ego_names.index("v_ego")] = v_ego / 30.0
    names = layout.car_names
    for i, (d_ego, d_car, v) in enumerate(cars):
        base = layout.ego_dim + i * layout.car_features
        o[base : base + layout.car_features] = 0.0
        o[base + names.index("p_ego_cross")] = d_ego / 100.0
        o[base + names.index("p")] = d_car / 100.0
        o[base + names.index("v")] = v / 30.0
    return o[None, :]


def test_time_gap_stops_only_for_a_car_arriving_with_ego():
    stg = env_kinds()["stg"]
    layout = stg.layout(stg.resolve({}), "observed")
    rule = TimeGap(layout, margin=2.0)
    # ego 40 m at 20 m/s (2 s); a car 30 m at 15 m/s (2 s): conflict
    assert rule.act(_obs(layout, 20, [(40, 30, 15)]), {})[0] == STOP
    # the same car 90 m away (6 s): no conflict; a car past its crossing point: none either
    assert rule.act(_obs(layout, 20, [(40, 90, 15), (40, -10, 15)]), {})[0] == 0
    # ego past the crossing point: no conflict whatever the car does
    assert rule.act(_obs(layout, 20, [(-5, 30, 15)]), {})[0] == 0
    assert (KeepSpeed(layout).act(np.zeros((3, layout.dim)), {}) == 0).all()


def test_the_baselines_run_as_kinds_on_the_stg_env():
    from tram.contract.agents import agent_kinds

    kinds = agent_kinds()
    assert {"stg_keep_speed", "stg_time_gap"} <= set(kinds)
    assert kinds["stg_time_gap"].resolve({"margin": 1.0}, {})[0]["margin"] == 1.0
