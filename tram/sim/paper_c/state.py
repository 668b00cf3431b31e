"""The batched Paper C state: numpy arrays with a leading batch axis E.

Car arrays have shape (E, C), C = params.n_obs_cars slots, of which the first N are alive for
the whole episode (cars are moved back, never removed: constant flow, Sect. 3.1). Slot j holds
the same car all episode; its generation `gen` counts how often it was moved back, and
`pend_stop` is the pre-drawn stop intention of its next generation, so the physics steps draw
no random numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tram.sim.array_state import ArrayState


@dataclass
class PaperCState(ArrayState):
    # ego and episode, (E,)
    ego_p: np.ndarray  # m, ego's front to the start of lane 0's conflict zone
    ego_v: np.ndarray  # m/s
    ego_a: np.ndarray  # m/s^2, ego's (limited) acceleration of the last physics step
    substep: np.ndarray  # int64, physics steps since reset (time = substep * dt_physics)
    steps: np.ndarray  # int64, decision steps since reset
    ep_index: np.ndarray  # int64, episode index (seeding coordinate)
    ep_key: np.ndarray  # uint64, counter-RNG key of (seed, episode index)
    ep_return: np.ndarray  # float64, undiscounted return so far
    bidir: np.ndarray  # bool, bidirectional crossing (else single)
    fallback_steps: np.ndarray  # int64, decisions that applied the fallback action a_safe
    # surrounding cars, (E, C)
    alive: np.ndarray  # bool, slot holds a car (slots 0..N-1)
    lane: np.ndarray  # int64, 0 = from the top (crossed first), 1 = from the bottom
    p: np.ndarray  # m, front to the start of its lane's conflict zone (p_o^s)
    v: np.ndarray  # m/s
    a: np.ndarray  # m/s^2, acceleration of the last physics step
    vdes: np.ndarray  # m/s, IDM desired speed
    stop: np.ndarray  # bool, stops at the intersection (hidden intention)
    gen: np.ndarray  # int64, times the car was moved back to its road's start
    pend_stop: np.ndarray  # bool, stop intention of generation gen + 1

    @classmethod
    def empty(cls, num_envs: int, n_cars: int) -> PaperCState:
        E, C = num_envs, n_cars
        f = lambda *s: np.zeros(s, dtype=np.float64)
        i = lambda *s: np.zeros(s, dtype=np.int64)
        b = lambda *s: np.zeros(s, dtype=bool)
        return cls(
            ego_p=f(E),
            ego_v=f(E),
            ego_a=f(E),
            substep=i(E),
            steps=i(E),
            ep_index=i(E),
            ep_key=np.zeros(E, dtype=np.uint64),
            ep_return=f(E),
            bidir=b(E),
            fallback_steps=i(E),
            alive=b(E, C),
            lane=i(E, C),
            p=f(E, C),
            v=f(E, C),
            a=f(E, C),
            vdes=np.ones((E, C)),
            stop=b(E, C),
            gen=i(E, C),
            pend_stop=b(E, C),
        )
