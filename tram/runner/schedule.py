"""Which ready job to run next, and how long the rest will take.

Longest first (the LPT rule), so that no core sits idle at the end of a sweep while one long
training runs alone. A job's cost is estimated per unit of work (an env step of training, an
episode of evaluation) from the recorded wall times of earlier runs of the same agent kind: the
run of the same budget when there is one, the median rate over that kind's runs otherwise, and
the agent kind's own estimate before anything of that kind was recorded (`train_step_cost`,
from its gradient steps per env step), and a per-job-kind default otherwise. A train job is ranked with the largest of
its dependents' costs added, so the trainings that unlock long evaluations go first.
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from dataclasses import dataclass, field

from sqlalchemy import select

from tram.runner.plan import Job
from tram.store.db import Store
from tram.store.models import Run

#: Seconds per unit before any run of a kind was recorded: about 800 train env steps/s with one
#: gradient step each, and 100 evaluation episodes/s (bench/bench_dqn.py, bench/bench_env.py).
DEFAULT_SECONDS_PER_UNIT = {"train": 1 / 800, "eval": 1 / 100}


def units(job_kind: str, config: dict) -> float:
    """Work in a job: training env steps, or evaluation episodes."""
    if job_kind == "train":
        return float(config.get("total_env_steps", 0))
    return float(config.get("episodes", 0))


@dataclass
class CostModel:
    #: (agent_kind, job kind) -> seconds per unit, median over recorded runs
    rate: dict[tuple[str, str], float] = field(default_factory=dict)
    #: config key -> recorded wall time of that very job (a retry, or another database's run)
    exact: dict[tuple[str, str, float], float] = field(default_factory=dict)

    def seconds(self, job: Job) -> float:
        n = units(job.kind, job.config)
        known = self.exact.get((job.agent_kind, job.kind, n))
        if known is not None:
            return known
        rate = self.rate.get((job.agent_kind, job.kind))
        if rate is None:
            rate = _prior_rate(job)
        return rate * n


def _prior_rate(job: Job) -> float:
    """Seconds per unit before any run of the job's agent kind was recorded."""
    from tram.contract.agents import agent_kinds

    kind = agent_kinds().get(job.agent_kind)
    if job.kind == "train" and kind is not None and kind.train_step_cost is not None:
        train = (job.config.get("agent") or {}).get("train") or {}
        return kind.train_step_cost(train)
    return DEFAULT_SECONDS_PER_UNIT[job.kind]


def cost_model(store: Store) -> CostModel:
    """Rates from every finished run in the database."""
    per_kind: dict[tuple[str, str], list[float]] = defaultdict(list)
    per_budget: dict[tuple[str, str, float], list[float]] = defaultdict(list)
    with store.session() as s:
        rows = s.execute(
            select(Run.agent_kind, Run.kind, Run.config, Run.wall_time_s).where(
                Run.status == "done", Run.wall_time_s.is_not(None)
            )
        ).all()
    for agent_kind, kind, config, wall in rows:
        n = units(kind, config or {})
        if n > 0 and wall > 0:
            per_kind[agent_kind, kind].append(wall / n)
            per_budget[agent_kind, kind, n].append(wall)
    return CostModel(
        rate={k: statistics.median(v) for k, v in per_kind.items()},
        exact={k: statistics.median(v) for k, v in per_budget.items()},
    )


def priorities(jobs: list[Job], model: CostModel) -> dict[str, float]:
    """Job key -> rank (larger first): own cost plus the largest dependent's cost."""
    cost = {j.key: model.seconds(j) for j in jobs}
    downstream: dict[str, float] = defaultdict(float)
    for j in jobs:
        for _, dep in j.deps:
            downstream[dep] = max(downstream[dep], cost[j.key])
    return {k: c + downstream[k] for k, c in cost.items()}


def remaining_seconds(
    pending: list[Job], running: list[tuple[Job, float]], model: CostModel, slots: int, now: float
) -> float:
    """A wall-time estimate of what is left: the work spread over the slots, and never less
    than the longest running job's remainder. `running` holds (job, start time) pairs, times
    from time.monotonic()."""
    left_running = [max(model.seconds(j) - (now - t0), 0.0) for j, t0 in running]
    total = sum(model.seconds(j) for j in pending) + sum(left_running)
    return max(total / max(slots, 1), max(left_running, default=0.0))
