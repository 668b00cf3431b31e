"""Benchmark Paper B's MPC planner (tram/control/mpc): solves per second of problem B.5.

    OMP_NUM_THREADS=1 python bench/bench_mpc.py [--sizes 1 64 1024] [--repeats 3]
                                               [--serial-max 64] [--quick]

Instances: random STG scenes (1-4 cars on one or two crossing roads, Paper B §5.3's spawn
ranges) under random actions, made into bounds by build_bounds; N = 100, dt = 1/30 s (§5.4).
About 40 % come out feasible. Three ways of solving E of them, timed in this process:

    (a) rebuilt   a new cvxpy problem for every solve (MPCProblem built and compiled anew),
                  Clarabel
    (b) compiled  one cvxpy DPP problem (MPCProblem) re-solved with new Parameter values,
                  Clarabel, one instance at a time (the reference, solve_reference)
    (c) batched   solve_batched: the E instances at once (numba interior-point kernel)

(a) and (b) solve one instance at a time, so their rate does not depend on E; they run on
the first min(E, --serial-max) instances (at least 8 for (a), 64 for (b) where E allows).
Prints per E the median over --repeats of solves/s (CPU time of this process, and wall) and
the ratios (c)/(b), (c)/(a), (b)/(a); exits non-zero if (b) recompiled (the cached
parametrised program replaced) or if (c)'s statuses differ from (b)'s.

Measured on the shared 2-core AMD EPYC (KVM), median of 3, solves/s by CPU time. With "no
bound" sent to Clarabel as its infinity (problem.CLARABEL_INF, dropped by its presolve), at a
load average of ~1.8:
    E = 1      (a) 33, (b) 182 (5.50 ms per solve), (c) 300
    E = 64     (a) 32, (b) 196 (5.09 ms),           (c) 6,416   (c)/(b) 33x
    E = 1024   (a) 33, (b) 185 (5.40 ms),           (c) 6,144   (c)/(b) 33x, (c)/(a) 185x
Before, with +-1e4 rows kept in the KKT system, at a load of ~8: (b) 8.5-12.5 ms ((c) does
not use the Parameter problem; its 4,079 and 4,897 then were the load's). Where (b)'s ~5 ms
go (load ~1.6, 200 instances): Clarabel's setup and solve
~3.3 ms (7-9 interior-point iterations on 400 variables and 300 + 800 rows; ~1.7 ms with
iterative refinement off, which the reference leaves on), cvxpy's mapping of the Parameter
values into the compiled program (ParamConeProg.apply_parameters) ~1.0 ms, the rest of
cvxpy's solve ~0.8 ms. The issue's 2 ms target is not met: Clarabel alone takes more.
About half the instances are infeasible, and most of those are settled by the bound check
without the kernel; (c) at E = 1 pays for its 8 lanes (LANES) with one instance in them.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import clarabel  # noqa: E402
import cvxpy as cp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
from machine import cpu_name  # noqa: E402  (bench/ is on sys.path)

from tram.control.mpc import (  # noqa: E402
    MPCParams,
    MPCProblem,
    build_bounds,
    solve_batched,
    solve_reference,
    stg_action_kinds,
)


def scenes(E: int, seed: int, prm: MPCParams):
    """(x0 (E, 3), v_ref (E,), lo, hi (E, N)) of E random STG scenes and actions."""
    rng = np.random.default_rng(seed)
    C = 4
    ego_p = rng.uniform(5.0, 55.0, E)
    d_cross = rng.choice([4.0, 8.0, 12.0, 25.0, 30.0, 40.0], E)
    lane = (rng.random((E, C)) < 0.5).astype(np.int64) * (rng.random(E) < 0.5)[:, None]
    ego_cross = ego_p[:, None] + lane * d_cross[:, None]
    car_p = rng.uniform(-5.0, 55.0, (E, C))
    car_v = rng.uniform(0.0, 30.0, (E, C))
    present = np.arange(C)[None, :] < rng.integers(1, C + 1, E)[:, None]
    x0 = np.stack([np.zeros(E), rng.uniform(2.0, 30.0, E), rng.uniform(-4.0, 4.0, E)], axis=1)
    kind, target = stg_action_kinds(rng.integers(0, 2 + C, E), prm)
    lo, hi = build_bounds(kind, target, ego_cross, car_p, car_v, present, prm, ego_p - 3.75)
    return x0, rng.uniform(10.0, 30.0, E), lo, hi


def timed(fn, *args, **kwargs) -> tuple[float, float, object]:
    """(CPU s, wall s, result) of fn(*args, **kwargs)."""
    t, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return time.process_time() - c, time.perf_counter() - t, out


def rebuilt(x0, v_ref, lo, hi, prm):
    """(a): a new problem, compiled anew, per instance."""
    return [MPCProblem(prm).solve_one(x0[e], v_ref[e], lo[e], hi[e])[0] for e in range(x0.shape[0])]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--serial-max", type=int, default=64, help="instances (a) and (b) solve")
    ap.add_argument("--quick", action="store_true", help="--sizes 1 16 --repeats 1 --serial-max 4")
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.repeats, args.serial_max = [1, 16], 1, 4
    prm = MPCParams()
    print(
        f"{cpu_name()}; python {platform.python_version()}, numpy {np.__version__}, "
        f"numba {numba.__version__}, cvxpy {cp.__version__}, clarabel {clarabel.__version__}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}"
    )
    try:
        print(f"load average {os.getloadavg()[0]:.1f} (other processes share these cores)")
    except OSError:
        pass
    print(
        f"MPC of Paper B: N = {prm.horizon}, dt = {prm.dt:.4f} s; solves/s from CPU time "
        f"(wall in brackets), median of {args.repeats}"
    )
    print(
        "(a) rebuilt cvxpy problem per solve; (b) compiled Parameter problem, one at a time; "
        "(c) solve_batched, all E at once"
    )
    # warm-up: numba's kernel (compiled or loaded from its cache), cvxpy's first compile
    w = scenes(8, 99, prm)
    solve_batched(*w, prm)
    problem = MPCProblem(prm)
    solve_reference(*[a[:2] for a in w], prm, problem=problem)
    cached = (problem.problem._cache.param_prog, problem.problem._cache.solving_chain)
    for E in args.sizes:
        x0, v_ref, lo, hi = scenes(E, E, prm)
        n_a = min(E, max(args.serial_max // 8, min(E, 8)))
        n_b = min(E, max(args.serial_max, min(E, 64)))
        rates = {"a": [], "b": [], "c": []}
        walls = {"a": [], "b": [], "c": []}
        ref_status = bat_status = None
        for _ in range(args.repeats):
            a_in = (x0[:n_a], v_ref[:n_a], lo[:n_a], hi[:n_a], prm)
            c, wl, _ = timed(rebuilt, *a_in)
            rates["a"].append(n_a / c)
            walls["a"].append(n_a / wl)
            b_in = (x0[:n_b], v_ref[:n_b], lo[:n_b], hi[:n_b], prm)
            c, wl, ref = timed(solve_reference, *b_in, problem=problem)
            rates["b"].append(n_b / c)
            walls["b"].append(n_b / wl)
            c, wl, bat = timed(solve_batched, x0, v_ref, lo, hi, prm)
            rates["c"].append(E / c)
            walls["c"].append(E / wl)
            ref_status, bat_status = ref.status, bat.status[:n_b]
        now = (problem.problem._cache.param_prog, problem.problem._cache.solving_chain)
        if now[0] is not cached[0] or now[1] is not cached[1]:
            sys.exit("(b) RECOMPILED: problem._cache.param_prog / solving_chain replaced")
        if not np.array_equal(ref_status, bat_status):
            sys.exit(f"E={E}: (c)'s statuses differ from (b)'s: {bat_status} vs {ref_status}")
        med = {k: statistics.median(v) for k, v in rates.items()}
        wmed = {k: statistics.median(v) for k, v in walls.items()}
        feasible = float(np.mean(bat.status == 0))
        print(
            f"E={E:5d} ({feasible:.0%} feasible): "
            f"(a) {med['a']:,.0f} [{wmed['a']:,.0f}] on {n_a}, "
            f"(b) {med['b']:,.0f} [{wmed['b']:,.0f}] on {n_b}, "
            f"(c) {med['c']:,.0f} [{wmed['c']:,.0f}] solves/s; "
            f"(c)/(b) {med['c'] / med['b']:.2f}x, (c)/(a) {med['c'] / med['a']:.2f}x, "
            f"(b)/(a) {med['b'] / med['a']:.2f}x; (b) {1e3 / med['b']:.2f} ms per solve"
        )
        sys.stdout.flush()


if __name__ == "__main__":
    main()
