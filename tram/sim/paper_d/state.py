"""The batched simulator state: plain numpy arrays with a leading batch axis E.

Car arrays have shape (E, C) with C = params.n_cars simulation slots. A slot keeps its index
for the whole episode; the car in it changes when the car passes the intersection and a new
one respawns (its spawn generation `gen` then increases). `pend_*` hold the pre-drawn values
of the slot's next generation, so the physics substeps need no random numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tram.sim.array_state import ArrayState


@dataclass
class SimState(ArrayState):
    # ego, (E,)
    ego_p: np.ndarray  # m, distance of ego's front to the near edge of the conflict zone
    ego_v: np.ndarray  # m/s
    stop_count: np.ndarray  # int64, consecutive physics substeps with ego standing still
    substep: np.ndarray  # int64, physics substeps since reset (time = substep * dt_physics)
    steps: np.ndarray  # int64, decision steps since reset
    ep_index: np.ndarray  # int64, episode index (seeding coordinate)
    ep_key: np.ndarray  # uint64, counter-RNG key of (seed, episode index)
    ep_return: np.ndarray  # float64, undiscounted return so far
    # crossing cars, (E, C)
    alive: np.ndarray  # bool, slot holds a car in the lane
    p: np.ndarray  # m, distance of the car's front to the near edge of the conflict zone
    v: np.ndarray  # m/s
    vdes: np.ndarray  # m/s, desired speed
    ab: np.ndarray  # m/s^2, IDM alpha_b
    yld: np.ndarray  # bool, hidden intention: True = yield, False = take way
    overtaker: np.ndarray  # bool, the conflict car of the overtake scenario (sec. 5.6)
    gen: np.ndarray  # int64, spawn generation of the car in the slot
    timer: np.ndarray  # s, respawn countdown of an empty slot
    stand: np.ndarray  # int64, consecutive substeps the car has stood still (v <= v_stop)
    released: np.ndarray  # bool, a yielding car that drives on (yield_release rule, latched)
    pend_delay: np.ndarray  # next generation: respawn delay (s)
    pend_v: np.ndarray  # next generation: initial speed
    pend_vdes: np.ndarray  # next generation: desired speed
    pend_ab: np.ndarray  # next generation: alpha_b
    pend_yld: np.ndarray  # next generation: intention
    pend_p: np.ndarray  # next generation: entry position of respawn_position = "uniform"

    @classmethod
    def empty(cls, num_envs: int, n_cars: int) -> SimState:
        E, C = num_envs, n_cars
        f = lambda *s: np.zeros(s, dtype=np.float64)  # noqa: E731
        i = lambda *s: np.zeros(s, dtype=np.int64)  # noqa: E731
        b = lambda *s: np.zeros(s, dtype=bool)  # noqa: E731
        return cls(
            ego_p=f(E),
            ego_v=f(E),
            stop_count=i(E),
            substep=i(E),
            steps=i(E),
            ep_index=i(E),
            ep_key=np.zeros(E, dtype=np.uint64),
            ep_return=f(E),
            alive=b(E, C),
            p=f(E, C),
            v=f(E, C),
            vdes=f(E, C),
            ab=f(E, C),
            yld=b(E, C),
            overtaker=b(E, C),
            gen=i(E, C),
            timer=f(E, C),
            stand=i(E, C),
            released=b(E, C),
            pend_delay=f(E, C),
            pend_v=f(E, C),
            pend_vdes=f(E, C),
            pend_ab=f(E, C),
            pend_yld=b(E, C),
            pend_p=f(E, C),
        )
