"""Random MPC instances for the tests and the benchmark: STG-like scenes (1-4 cars on one
or two crossing roads, Paper B §5.3's spawn ranges) under random actions, made into bounds by
build_bounds, so that every kind and both outcomes (feasible, infeasible) occur."""

from __future__ import annotations

import numpy as np

from tram.control.mpc import MPCParams, build_bounds, stg_action_kinds


def random_instances(E: int, seed: int, prm: MPCParams, n_cars: int = 4):
    """(x0 (E, 3), v_ref (E,), lo (E, N), hi (E, N), kind (E,)) of E random scenes."""
    rng = np.random.default_rng(seed)
    C = n_cars
    ego_p = rng.uniform(5.0, 55.0, E)  # ego's distance to go to the first crossing point
    d_cross = rng.choice([4.0, 8.0, 12.0, 25.0, 30.0, 40.0], E)
    lane = (rng.random((E, C)) < 0.5).astype(np.int64) * (rng.random(E) < 0.5)[:, None]
    ego_cross = ego_p[:, None] + lane * d_cross[:, None]
    car_p = rng.uniform(-5.0, 55.0, (E, C))
    car_v = rng.uniform(0.0, 30.0, (E, C))
    present = np.arange(C)[None, :] < rng.integers(1, C + 1, E)[:, None]
    x0 = np.stack([np.zeros(E), rng.uniform(2.0, 30.0, E), rng.uniform(-4.0, 4.0, E)], axis=1)
    action = rng.integers(0, 2 + C, E)
    kind, target = stg_action_kinds(action, prm)
    stop_line = ego_p - 3.75
    lo, hi = build_bounds(kind, target, ego_cross, car_p, car_v, present, prm, stop_line)
    v_ref = rng.uniform(10.0, 30.0, E)
    return x0, v_ref, lo, hi, kind
