"""Paper D intersection simulator (IDM cars with hidden take-way/yield intentions), vectorised
over a batch of environments.

Modules: params (IntersectionParams), state (SimState), spawn, dynamics (numpy decision step),
kernel_numba (the same step compiled, optional), observation (D.11-D.14), core
(IntersectionSim, the array core), vector_env / env (gymnasium), reference (per-env Python
loop, for tests and benchmarks), outcomes, foresight (policy bounds that look ahead in the
simulator) and kind (the env kind "paperD"). The public names are re-exported lazily by
`tram.sim`; this package imports none of its modules, so that loading `kind` stays cheap.
"""
