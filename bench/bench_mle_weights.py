"""Benchmark MLEMTRL's weight estimation (thesis Paper E §5.1, E.5) as it runs: re-solves as data grow.

    OMP_NUM_THREADS=1 python bench/bench_mle_weights.py [--repeats 3] [--solves 50] [--quick]

The maximum-likelihood weights w on the simplex over K source models
(tram/transfer/estimate.py), re-estimated `--solves` times while the target's data grow (the
counts or the sufficient statistics accumulate one batch of transitions per re-estimation),
for four cases:

    chain 5x2, K = 3        TabularMLE; Chain-like sources (forward / back with a slip
                            probability per state, so the three sources are affinely
                            independent and w is identifiable), 20 transitions per re-estimation
    random 20x4, K = 8      TabularMLE; Dirichlet sources, a target off their hull, 200 per step
    lqr 4/1, K = 5          LinearGaussianMLE; dm_control's lqr_2_1 (tram.sim.paper_e.lqr),
                            sources of different stiffness draws and time steps, one episode of
                            20 transitions per re-estimation
    lqr 12/2, K = 5         the same on lqr_6_2, 40 transitions per re-estimation

and three ways of solving each, timed in interleaved sequences (a b c a b c ...) in this process:

    (a) compiled   tram's default: one cvxpy DPP problem with the data as cp.Parameter,
                   compiled on the first solve and re-solved with Clarabel (`method="clarabel"`)
    (b) slsqp      scipy's SLSQP, the paper's optimiser, warm-started from the last weights
    (c) rebuilt    the baseline: a new cp.Problem with the data as constants for every solve,
                   Clarabel with the same options (estimate.CLARABEL_OPTIONS)

Prints per solve the median wall and CPU time of this process (solves 2..n; the first solve,
with the estimator's construction and (a)'s compilation, in its own column), the slowest
solve (wall), the sequence's median total (construction included), and the ratios (c)/this
and (b)/this of the median CPU time per solve; then cvxpy's compile time per solve
and the number of full reduction-chain passes (a) and (c) made, and max |w_a - w_b| and
max |w_a - w_c| over the sequence. Exits non-zero if (a) recompiled: after its first solve
the problem's cached parametrised program (`problem._cache.param_prog`) and solving chain
must stay the same objects, and SolvingChain.apply (the full compilation, which cvxpy's fast
path for a cached DPP problem skips) must have run exactly once in the sequence.
(`problem.compilation_time` is no such signal in cvxpy 1.9: the fast path sets it on every
solve, to the time it takes to put the new parameter values into Clarabel's data.)
(c) solves as tram's _solve_clarabel does (CLARABEL_OPTIONS, then estimate.CLARABEL_RETRY,
Clarabel's defaults, where that exists); a solve that called Clarabel twice is listed as a
retry, and one where Clarabel gave no answer at all (SolverError / RuntimeError) is timed,
counted, printed as a WARNING and left out of the differences.

On a 2-core AMD EPYC (KVM), cvxpy 1.9.4, Clarabel 0.11.1: (a) re-solves 2.7-3.7x faster than
(c) where cvxpy's compilation dominates (chain, both LQRs: ~2-3.3 ms against ~6.5-9.4 ms),
1.1x on the random case, where Clarabel's own ~80 ms for 1,600 exponential cones dominates;
SLSQP's median solve is ~0.7-1.7 ms throughout (80x (a) on the random case), with slow
outliers (~90 ms on lqr 12/2, whose sequence then takes it longer than (a)). Weights agree to
< 1e-6, except on the random case's solves 9 and 38, where Clarabel stalls at 1e-12 and the
retry's default tolerances leave w 3e-6 / 1.1e-5 off SLSQP's; (a) and (c) stall on the same
solves (9, 20, 38) and agree bitwise there.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import clarabel
import cvxpy as cp
import numpy as np
import scipy
from cvxpy.reductions.solvers.solving_chain import SolvingChain
from machine import cpu_name  # bench/ is on sys.path

from tram.sim.paper_e.lqr import LqrParams, linear_model
from tram.transfer import estimate
from tram.transfer.estimate import (
    CLARABEL_OPTIONS,
    LinearGaussianMLE,
    LinearGaussianStats,
    TabularMLE,
    TabularStats,
    mix,
)

METHODS = ("compiled", "slsqp", "rebuilt")
#: the fallback options of tram's _solve_clarabel, if this estimate.py has one
CLARABEL_RETRY: dict | None = getattr(estimate, "CLARABEL_RETRY", None)


# --------------------------------------------------------------------------------------------
# the cases: sources and a sequence of growing statistics
# --------------------------------------------------------------------------------------------


@dataclass
class Case:
    name: str
    note: str
    estimator: Callable[[str], Any]  # method -> a fresh TabularMLE / LinearGaussianMLE
    rebuilt: Callable[[Any], tuple[np.ndarray, cp.Problem]]  # stats -> w, by a new cp.Problem
    stats: list  # the data after each re-estimation (cumulative)


def _solve_fresh(objective, w: cp.Variable) -> tuple[np.ndarray, cp.Problem]:
    """A new problem, solved as tram's _solve_clarabel solves: CLARABEL_OPTIONS, then (where
    estimate.py has one) a retry with CLARABEL_RETRY if Clarabel stops without an answer."""
    problem = cp.Problem(cp.Maximize(objective), [cp.sum(w) == 1])
    for options in (CLARABEL_OPTIONS, CLARABEL_RETRY):
        if options is None:
            break
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            try:
                problem.solve(solver=cp.CLARABEL, warm_start=False, **options)
            except cp.error.SolverError:
                continue
        if w.value is not None and problem.status in ("optimal", "optimal_inaccurate"):
            v = np.clip(np.asarray(w.value), 0.0, None)
            return v / v.sum(), problem
    raise RuntimeError(f"Clarabel did not solve the rebuilt MLE: {problem.status}")


def chain_like(slips: np.ndarray) -> np.ndarray:
    """P[s, a, s'] of a 5-state Chain (a 0: forward, a 1: back to 0) with a slip per state."""
    n = len(slips)
    P = np.zeros((n, 2, n))
    for s, p in enumerate(slips):
        fwd = min(s + 1, n - 1)
        P[s, 0, fwd] += 1 - p
        P[s, 0, 0] += p
        P[s, 1, 0] += 1 - p
        P[s, 1, fwd] += p
    return P


def tabular_stats(
    target: np.ndarray, per_step: int, steps: int, rng: np.random.Generator
) -> list[TabularStats]:
    """Counts of one trajectory under random actions, after each `per_step` transitions."""
    S, A, _ = target.shape
    counts = np.zeros_like(target)
    out, s = [], 0
    for _ in range(steps):
        for _ in range(per_step):
            a = int(rng.integers(A))
            s2 = int(rng.choice(S, p=target[s, a]))
            counts[s, a, s2] += 1.0
            s = s2
        out.append(TabularStats(counts.copy()))
    return out


def tabular_case(name, note, sources, target, per_step, steps, rng) -> Case:
    flat = sources.reshape(len(sources), -1)
    support = np.flatnonzero(flat.max(axis=0) > 0)
    X = flat[:, support].T  # (E, K): the entries some source allows, as TabularMLE keeps them

    def rebuilt(stats: TabularStats) -> tuple[np.ndarray, cp.Problem]:
        n = stats.counts.reshape(-1)[support]
        w = cp.Variable(len(sources), nonneg=True)
        return _solve_fresh((n / n.sum()) @ cp.log(X @ w), w)

    stats = tabular_stats(target, per_step, steps, rng)
    return Case(name, note, lambda m: TabularMLE(sources, method=m), rebuilt, stats)


def lqr_case(name, n_bodies, n_act, k, per_step, steps, rng) -> Case:
    """Sources: the LQR task of stiffness draw i and time step dt_i (a different dt per
    source keeps the sources affinely independent: A is affine in the stiffness alone)."""
    models = [
        linear_model(LqrParams(n_bodies=n_bodies, n_actuators=n_act, task_seed=i, dt=float(dt)))
        for i, dt in enumerate(rng.uniform(0.02, 0.04, size=k))
    ]
    A = np.stack([m[0] for m in models])
    B = np.stack([m[1] for m in models])
    ds = A.shape[1]
    sigma = 1e-4 * np.eye(ds)
    At, Bt = linear_model(LqrParams(n_bodies=n_bodies, n_actuators=n_act, task_seed=99, dt=0.03))
    stats, total = [], None
    for _ in range(steps):  # one episode per re-estimation, random exploratory controls
        x = np.zeros((per_step + 1, ds))
        x[0, :n_bodies] = rng.normal(size=n_bodies)
        x[0, :n_bodies] *= np.sqrt(2.0) / np.linalg.norm(x[0, :n_bodies])
        u = rng.normal(size=(per_step, n_act)) * 10.0
        for t in range(per_step):
            x[t + 1] = At @ x[t] + Bt @ u[t] + rng.normal(size=ds) * 1e-2
        ep = LinearGaussianStats.from_transitions(x[:-1], u, x[1:])
        total = ep if total is None else total + ep
        stats.append(total)

    F = np.concatenate([A, B], axis=2)  # (K, ds, dz)
    si = np.linalg.inv(sigma)
    W = np.linalg.cholesky(si).T

    def rebuilt(st: LinearGaussianStats) -> tuple[np.ndarray, cp.Problem]:
        # L(w) = const + b'w - 1/2 |M w|^2 (the estimator's docstring), scaled by 1/n
        b = np.array([np.trace(si @ Fk @ st.szy) for Fk in F]) / st.n
        vals, vecs = np.linalg.eigh(0.5 * (st.szz + st.szz.T))
        C = vecs * np.sqrt(np.clip(vals, 0.0, None))
        M = np.stack([(W @ Fk @ C).reshape(-1) for Fk in F], axis=1) / np.sqrt(st.n)
        w = cp.Variable(k, nonneg=True)
        return _solve_fresh(b @ w - 0.5 * cp.sum_squares(M @ w), w)

    note = (
        f"ds {ds}, da {n_act}, {per_step} transitions per re-estimation, "
        f"{per_step * steps} at the end"
    )
    return Case(name, note, lambda m: LinearGaussianMLE(A, B, sigma, method=m), rebuilt, stats)


def make_cases(steps: int) -> list[Case]:
    rng = np.random.default_rng(0)
    slips = rng.uniform(0.0, 0.5, size=(3, 5))
    chain = np.stack([chain_like(p) for p in slips])
    chain_target = chain_like(rng.uniform(0.0, 0.5, size=5))  # off the sources' hull
    P = rng.dirichlet(np.ones(20), size=(8, 20, 4))
    target = 0.7 * mix(rng.dirichlet(np.ones(8)), P) + 0.3 * rng.dirichlet(np.ones(20), (20, 4))
    return [
        tabular_case(
            "chain 5x2, K = 3",
            f"5 states x 2 actions, 20 transitions per re-estimation, {20 * steps} at the end",
            chain,
            chain_target,
            20,
            steps,
            rng,
        ),
        tabular_case(
            "random 20x4, K = 8",
            f"20 states x 4 actions, 200 transitions per re-estimation, {200 * steps} at the end",
            P,
            target,
            200,
            steps,
            rng,
        ),
        lqr_case("lqr 4/1, K = 5", 2, 1, 5, 20, steps, rng),
        lqr_case("lqr 12/2, K = 5", 6, 2, 5, 40, steps, rng),
    ]


# --------------------------------------------------------------------------------------------
# timing and the recompilation check
# --------------------------------------------------------------------------------------------


@contextmanager
def count_cvxpy_calls() -> Iterator[Counter]:
    """Count cvxpy's full compilations ("apply": SolvingChain.apply, which the fast path of a
    cached DPP problem skips) and solver calls (SolvingChain.solve_via_data)."""
    calls: Counter = Counter()
    saved = {name: SolvingChain.__dict__.get(name) for name in ("apply", "solve_via_data")}

    def counted(name: str):
        original = getattr(SolvingChain, name)

        def method(self, *args, **kwargs):
            calls[name] += 1
            return original(self, *args, **kwargs)

        return method

    for name in saved:
        setattr(SolvingChain, name, counted(name))
    try:
        yield calls
    finally:
        for name, own in saved.items():
            if own is None:
                delattr(SolvingChain, name)
            else:
                setattr(SolvingChain, name, own)


@dataclass
class Sequence:
    first: float  # wall s: construction + first solve
    wall: list[float]  # per solve, solves 2..n
    cpu: list[float]
    total: float  # wall s of the whole sequence, construction included
    weights: list[np.ndarray | None]  # None where the solver failed
    compile_s: list[float]  # cvxpy's compilation_time per solve (the Clarabel methods)
    passes: int  # full compilations (SolvingChain.apply) in the sequence
    retried: list[int]  # the solves (1-based) that called Clarabel more than once
    failed: list[int]  # the solves (1-based) where Clarabel stopped without an answer


def run_sequence(case: Case, method: str, calls: Counter) -> Sequence:
    """One run's re-estimations with `method`, timing each solve; for (a) the recompilation
    check after every solve (exits the process if the cached program was replaced)."""
    wall, cpu, weights, compile_s, failed, retried = [], [], [], [], [], []
    passes_before = calls["apply"]
    t0 = time.perf_counter()
    mle = None
    if method != "rebuilt":
        mle = case.estimator("clarabel" if method == "compiled" else "slsqp")
    first, cached = 0.0, None
    for i, st in enumerate(case.stats):
        solver_calls = calls["solve_via_data"]
        t, c = time.perf_counter(), time.process_time()
        w = prob = None
        try:
            if mle is None:
                w, prob = case.rebuilt(st)
            else:
                w = mle.solve(st)
        except (cp.error.SolverError, RuntimeError):  # Clarabel gave up: counted, timed
            failed.append(i + 1)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        if calls["solve_via_data"] - solver_calls > 1:
            retried.append(i + 1)
        if i == 0:
            first = time.perf_counter() - t0
        else:
            wall.append(dt)
            cpu.append(dc)
        weights.append(w)
        if method == "slsqp":
            continue
        if method == "compiled":
            prob = mle._problem
            now = (prob._cache.param_prog, prob._cache.solving_chain)
            if cached is None:
                cached = now
                if now[0] is None or now[1] is None:
                    sys.exit(f"{case.name}: (a) cached no parametrised program after solve 1")
            elif now[0] is not cached[0] or now[1] is not cached[1]:
                sys.exit(
                    f"{case.name}: (a) RECOMPILED at solve {i + 1}: "
                    "problem._cache.param_prog / solving_chain replaced"
                )
        if w is not None:
            compile_s.append(prob.compilation_time)
    total = time.perf_counter() - t0
    n = calls["apply"] - passes_before
    if method == "compiled" and n != 1:
        sys.exit(f"{case.name}: (a) RECOMPILED: {n} full compilations in {len(case.stats)} solves")
    return Sequence(first, wall, cpu, total, weights, compile_s, n, retried, failed)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3, help="sequences per method, interleaved")
    ap.add_argument("--solves", type=int, default=50, help="re-estimations per sequence")
    ap.add_argument("--quick", action="store_true", help="--repeats 1 --solves 8")
    args = ap.parse_args()
    if args.quick:
        args.repeats, args.solves = 1, 8
    if args.solves < 2:
        ap.error("--solves must be >= 2")
    print(
        f"{cpu_name()}; python {platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, cvxpy {cp.__version__}, clarabel {clarabel.__version__}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}"
    )
    print(
        f"MLE mixture weights, {args.solves} re-estimations per sequence as the data grow; "
        f"{args.repeats} interleaved sequences per method; per solve = median over solves "
        f"2..{args.solves} (ms), 1st = construction + first solve, seq = median sequence total"
    )
    print(
        "(a) compiled: cp.Parameter problem re-solved (Clarabel); (b) slsqp; "
        "(c) rebuilt: new cp.Problem of constants per solve (Clarabel, same options)"
    )
    cases = make_cases(args.solves)
    with count_cvxpy_calls() as calls:
        for case in cases:
            runs: dict[str, list[Sequence]] = {m: [] for m in METHODS}
            for m in METHODS:  # warm-up: imports, cvxpy's and numpy's first-call costs
                run_sequence(replace(case, stats=case.stats[:2]), m, calls)
            for _ in range(args.repeats):
                for m in METHODS:
                    runs[m].append(run_sequence(case, m, calls))
            report(case, runs)


def report(case: Case, runs: dict[str, list[Sequence]]) -> None:
    med = {
        m: {
            "wall": statistics.median(x for s in seqs for x in s.wall) * 1e3,
            "cpu": statistics.median(x for s in seqs for x in s.cpu) * 1e3,
            "max": max(x for s in seqs for x in s.wall) * 1e3,
            "first": statistics.median(s.first for s in seqs) * 1e3,
            "total": statistics.median(s.total for s in seqs) * 1e3,
        }
        for m, seqs in runs.items()
    }
    print(f"\n{case.name}: {case.note}")
    print(
        f"  {'ms':13s} {'1st':>8s} {'wall/solve':>11s} {'cpu/solve':>10s} {'max':>8s} "
        f"{'seq':>9s} {'(c)/this':>9s} {'(b)/this':>9s}"
    )
    for tag, m in zip("abc", METHODS):
        r = med[m]
        print(
            f"  ({tag}) {m:9s} {r['first']:8.2f} {r['wall']:11.3f} {r['cpu']:10.3f} "
            f"{r['max']:8.2f} {r['total']:9.1f} {med['rebuilt']['cpu'] / r['cpu']:8.2f}x "
            f"{med['slsqp']['cpu'] / r['cpu']:8.2f}x"
        )
    a, c = runs["compiled"], runs["rebuilt"]
    n = len(case.stats)
    print(
        "  cvxpy compile per solve (problem.compilation_time, median): "
        f"(a) {statistics.median(s.compile_s[0] for s in a) * 1e3:.2f} ms on solve 1, then "
        f"{statistics.median(x for s in a for x in s.compile_s[1:]) * 1e3:.3f} ms; "
        f"(c) {statistics.median(x for s in c for x in s.compile_s) * 1e3:.2f} ms"
    )
    print(
        f"  full compilations (SolvingChain.apply) per {n} solves: "
        f"(a) {'/'.join(str(s.passes) for s in a)}, (c) {'/'.join(str(s.passes) for s in c)}; "
        "(a) kept the same param_prog and solving chain after solve 1: no recompilation"
    )
    print(
        f"  max |w_a - w_b| = {max_diff(a, runs['slsqp']):.1e}, max |w_a - w_c| = {max_diff(a, c):.1e}"
    )
    for tag, m in zip("abc", METHODS):
        retries = [s.retried for s in runs[m]]
        if any(retries):
            print(
                f"  ({tag}) {m}: Clarabel stalled at CLARABEL_OPTIONS and was called again "
                f"(CLARABEL_RETRY) at solves {' / '.join(','.join(map(str, f)) or '-' for f in retries)}"
            )
        fails = [s.failed for s in runs[m]]
        if any(fails):
            print(
                f"  WARNING ({tag}) {m}: Clarabel stopped without a solution (cvxpy SolverError) "
                f"at solves {' / '.join(','.join(map(str, f)) or '-' for f in fails)} "
                "(timed; left out of the differences)"
            )
    sys.stdout.flush()


def max_diff(x: list[Sequence], y: list[Sequence]) -> float:
    """max |w_x - w_y| over the solves both methods answered."""
    d = [
        float(np.max(np.abs(wx - wy)))
        for sx, sy in zip(x, y)
        for wx, wy in zip(sx.weights, sy.weights)
        if wx is not None and wy is not None
    ]
    return max(d, default=float("nan"))


if __name__ == "__main__":
    main()
