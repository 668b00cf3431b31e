"""The batched STG state: numpy arrays with a leading batch axis E.

Car arrays have shape (E, C), C = params.n_obs_cars slots, of which the first N are alive for
the whole episode; slot j holds the same car all episode (car j + 1 of the actions). They are
allocated column-major (Fortran order): every operation that broadcasts an ego quantity (E,)
over the cars, or reads one slot, then runs along contiguous memory (numpy keeps the order
through its elementwise operations), which is 2-4 times faster than row-major with C = 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tram.sim.array_state import ArrayState

TAKE_WAY, GIVE_WAY, CAUTIOUS = 0, 1, 2  # intentions (Paper A §6.1, Paper B §4.3)
INTENTIONS = ("take_way", "give_way", "cautious")


@dataclass
class STGState(ArrayState):
    # ego and episode, (E,)
    ego_p: np.ndarray  # m, ego's centre to the first crossing point (distance to go)
    ego_v: np.ndarray  # m/s
    ego_a: np.ndarray  # m/s^2, ego's acceleration of the last physics step
    substep: np.ndarray  # int64, physics steps since reset (time = substep * dt_physics)
    steps: np.ndarray  # int64, decision steps since reset
    ep_index: np.ndarray  # int64, episode index (seeding coordinate)
    ep_key: np.ndarray  # uint64, counter-RNG key of (seed, episode index)
    ep_return: np.ndarray  # float64, undiscounted return so far
    invalid_actions: np.ndarray  # int64, decisions that chose a car that is not there
    # surrounding cars, (E, C)
    alive: np.ndarray  # bool, slot holds a car (slots 0..N-1)
    lane: np.ndarray  # int64, the road it drives: crossing point 0 or 1
    p: np.ndarray  # m, centre to its crossing point (distance to go)
    v: np.ndarray  # m/s
    a: np.ndarray  # m/s^2, acceleration of the last physics step
    v_set: np.ndarray  # m/s, set speed of its A.1 (its initial speed)
    intention: np.ndarray  # int8, TAKE_WAY, GIVE_WAY or CAUTIOUS (hidden)

    @classmethod
    def empty(cls, num_envs: int, n_cars: int) -> STGState:
        E, C = num_envs, n_cars
        f = lambda *s: np.zeros(s, dtype=np.float64, order="F")
        i = lambda *s: np.zeros(s, dtype=np.int64, order="F")
        return cls(
            ego_p=f(E),
            ego_v=f(E),
            ego_a=f(E),
            substep=i(E),
            steps=i(E),
            ep_index=i(E),
            ep_key=np.zeros(E, dtype=np.uint64),
            ep_return=f(E),
            invalid_actions=i(E),
            alive=np.zeros((E, C), dtype=bool, order="F"),
            lane=i(E, C),
            p=f(E, C),
            v=f(E, C),
            a=f(E, C),
            v_set=f(E, C),
            intention=np.zeros((E, C), dtype=np.int8, order="F"),
        )
