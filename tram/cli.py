"""The `tram` command line: plan and run sweeps, inspect runs, regenerate thesis tables."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)
from rich.table import Table

from tram.errors import TramError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="tram: learning when to drive in uncertain intersection scenarios.")
console = Console()
err_console = Console(stderr=True)

DB_HELP = "SQLAlchemy URL of the results database (default: $TRAM_DB or sqlite:///results/tram.db)"
EXP_HELP = "Path of experiments.toml"


def _fail(exc: TramError) -> None:
    err_console.print(f"[bold red]error:[/] {exc.line()}", highlight=False, soft_wrap=True)
    raise typer.Exit(exc.exit_code)


def _one_line_errors(what: str):
    """A command so decorated never ends in a traceback: an unexpected failure becomes one
    error line naming it, exit 2, like bad input (TRAM_TRACEBACK=1 re-raises it instead)."""
    def decorate(fn):
        @functools.wraps(fn)
        def command(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except TramError as exc:
                _fail(exc)
            except (typer.Exit, typer.Abort, typer.BadParameter):
                raise
            except Exception as exc:  # everything else: the point of the wrapper
                if os.environ.get("TRAM_TRACEBACK"):
                    raise
                first = (str(exc).strip().splitlines() or [""])[0]
                _fail(TramError(f"cannot build the {what}: {type(exc).__name__}: {first}",
                                "a bug in tram, not in your input: rerun with TRAM_TRACEBACK=1 "
                                "for the traceback and report it"))
        return command
    return decorate


_OPEN_STORES: list = []


@app.callback()
def _main(ctx: typer.Context) -> None:
    ctx.call_on_close(_close_stores)  # runs when the command ends, error or not


def _open_store(db: str | None, create: bool = False):
    """Open the results database; it is closed when the command ends, so its file is settled
    on disk (WAL checkpointed) then rather than whenever the garbage collector gets to it."""
    from tram.store import open_store

    store = open_store(db, create=create)
    _OPEN_STORES.append(store)
    return store


def _close_stores() -> None:
    while _OPEN_STORES:
        _OPEN_STORES.pop().close()


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@app.command()
def sweep(
    name: str = typer.Argument(..., help="Experiment name in experiments.toml (e.g. smoke, paperD)"),
    profile: Optional[str] = typer.Option(None, "--profile", "-p",
                                          help="Budget profile (smoke, quick, paper)"),
    workers: Optional[int] = typer.Option(None, "--workers", "-w",
                                          help="Worker processes (default: one per core; "
                                          "0 = run in this process)"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
    experiments: Path = typer.Option(Path("experiments.toml"), "--experiments", "-e",
                                     help=EXP_HELP),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the plan and exit"),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="Rerun failed jobs"),
    eval_batch: Optional[int] = typer.Option(None, "--eval-batch",
                                             help="Environments per evaluation batch"),
    lease_timeout: float = typer.Option(
        120.0, "--lease-timeout", min=1.0, envvar="TRAM_LEASE_TIMEOUT",
        help="Seconds without a heartbeat after which another sweep's job is taken over"),
) -> None:
    """Run every job of an experiment that is not done yet (resumable, idempotent). Several
    sweeps may run on one database at once: each job runs exactly once."""
    from tram.config import load_experiments
    from tram.runner.plan import plan
    from tram.runner.provenance import code_version

    try:
        file = load_experiments(experiments)  # validated before the database is touched
        jobs = plan(file, name, profile)
        prof = file.profile(profile or file.experiment(name).profile)
        store = _open_store(db, create=True)
    except TramError as exc:
        _fail(exc)
    if dry_run:
        _print_plan(jobs, store.statuses(j.key for j in jobs), name, prof.name)
        return
    sha = hashlib.sha256(experiments.read_bytes()).hexdigest()
    store.add_sweep(name, prof.name, sha, code_version()[0], [j.row() for j in jobs],
                    deps=[d for j in jobs for d in j.dep_rows()])
    n_workers = _cpu_count() if workers is None else max(workers, 0)
    summary = _run_with_progress(store, jobs, n_workers, eval_batch or prof.eval_batch,
                                 retry_failed, lease_timeout)
    _print_summary(summary, store.url)
    if summary.interrupted:
        raise typer.Exit(130)
    if not summary.ok:
        raise typer.Exit(1)


def _run_with_progress(store, jobs, workers, eval_batch, retry_failed=False,
                       lease_timeout=120.0):
    from tram.runner.coordinator import run_jobs

    state = {"running": 0, "episodes": 0, "env_steps": 0, "failed": 0, "t0": time.perf_counter()}
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TextColumn("ETA"),
               TimeRemainingColumn()]
    with Progress(*columns, console=console, transient=False) as progress:
        task = progress.add_task("jobs", total=len(jobs), info="")

        def refresh() -> None:
            dt = max(time.perf_counter() - state["t0"], 1e-9)
            info = (f"running {state['running']} · {state['episodes'] / dt:,.0f} episodes/s"
                    f" · {state['env_steps'] / dt:,.0f} train steps/s"
                    f" · failed {state['failed']}")
            progress.update(task, info=info)

        def events(name: str, data: dict) -> None:
            if name == "start":
                progress.update(task, completed=data["done"])
            elif name == "submitted":
                state["running"] = data["running"]
            elif name in ("done", "failed"):
                state["running"] = data["running"]
                progress.advance(task)
                if name == "done" and not progress.console.is_terminal:
                    j = data["job"]  # logs get a line per job; terminals have the bar
                    progress.console.print(f"done {j.kind} {j.agent} / {j.scenario} seed {j.seed}"
                                           f" ({data['result'].get('wall_time_s', 0):.1f} s)",
                                           highlight=False)
                if name == "failed":
                    state["failed"] += 1
                    j = data["job"]
                    last = data["error"].strip().splitlines()[-1]
                    progress.console.print(f"[red]failed[/] {j.kind} {j.agent} / {j.scenario} "
                                           f"seed {j.seed} ({j.key[:12]}): {last}",
                                           highlight=False)
            elif name in ("blocked", "done_elsewhere"):
                progress.advance(task)
            elif name == "lease_lost":
                progress.advance(task)
                progress.console.print(f"[yellow]lease lost[/] {data['error']}", highlight=False)
            elif name == "episodes":
                state["episodes"] += data["n"]
            elif name == "env_steps":
                state["env_steps"] += data["n"]
            elif name == "interrupted":
                progress.console.print("[yellow]interrupted: unfinished jobs stay pending; "
                                       "rerun the same command to resume[/]")
            refresh()

        return run_jobs(store, jobs, workers=workers, eval_batch=eval_batch,
                        retry_failed=retry_failed, lease_timeout_s=lease_timeout, events=events)


def _print_plan(jobs, statuses, name: str, profile: str) -> None:
    from collections import Counter

    counts: Counter = Counter()
    for j in jobs:
        counts[(j.agent, j.scenario, j.kind, statuses.get(j.key, "new"))] += 1
    t = Table(title=f"plan: experiment {name}, profile {profile} ({len(jobs)} jobs)")
    for c in ("agent", "scenario", "kind", "done", "pending", "failed", "running"):
        t.add_column(c, justify="right" if c in ("done", "pending", "failed", "running") else "left")
    keys = sorted({k[:3] for k in counts})
    for agent, scen, kind in keys:
        get = lambda s: counts[(agent, scen, kind, s)]  # noqa: E731
        t.add_row(agent, scen, kind, str(get("done")), str(get("pending") + get("new")),
                  str(get("failed")), str(get("running")))
    console.print(t)


def _print_summary(summary, url: str) -> None:
    elsewhere = (f", {summary.done_elsewhere} done by another sweep meanwhile"
                 if summary.done_elsewhere else "")
    console.print(f"{summary.total} jobs: {summary.already_done} already done, {summary.ran} ran"
                  f"{elsewhere}, "
                  f"{len(summary.failed)} failed, {len(summary.blocked)} blocked by failed "
                  f"dependencies, {summary.skipped_failed} failed earlier (not retried) · {url}",
                  highlight=False)
    if summary.failed or summary.skipped_failed:
        err_console.print("some jobs failed: inspect with `tram runs --status failed` and "
                          "`tram show RUN`; rerun them with `--retry-failed`", highlight=False)


class Status(str, Enum):
    pending = "pending"
    running = "running"
    done = "done"
    failed = "failed"


class Fmt(str, Enum):
    terminal = "terminal"
    md = "md"
    latex = "latex"
    csv = "csv"


@app.command()
@_one_line_errors("report")
def report(
    table: Optional[str] = typer.Option(None, "--table", "-t", help="Thesis table number (3, 4)"),
    list_tables: bool = typer.Option(False, "--list", help="List the tables tram can regenerate"),
    fmt: Fmt = typer.Option(Fmt.terminal, "--format", "-f", help="Output format"),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write to this file"),
    wide: bool = typer.Option(False, "--wide", help="Every column (the default fits 80 "
                              "columns: the thesis table's columns)"),
    profile: Optional[str] = typer.Option(None, "--profile", "-p", help="Only runs of this profile"),
    scenario: Optional[str] = typer.Option(None, "--scenario", help="Override the table's scenario"),
    figure: Optional[str] = typer.Option(None, "--figure", help="Thesis figure number (5, 6, 8)"),
    agent: Optional[str] = typer.Option(None, "--agent",
                                        help="Agent to plot (defaults: Fig. 5 dqn, 6 qmdp, "
                                        "8 qmdp-ie)"),
    episode: int = typer.Option(0, "--episode", help="Evaluation episode drawn by --figure 6"),
    belief: bool = typer.Option(False, "--belief", help="Particle-filter quality: intention "
                                "Brier score, log loss, accuracy by time since first seen"),
    curves: Optional[list[str]] = typer.Option(None, "--curves",
                                               help="Plot learning curves of these train runs"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
    experiments: Path = typer.Option(Path("experiments.toml"), "--experiments", "-e", help=EXP_HELP),
) -> None:
    """Regenerate a thesis table or figure from the database, with intervals and the paper's
    values."""
    from tram.report.render import to_csv, to_latex, to_markdown, to_rich
    from tram.report.tables import TABLES, build_outcome_table

    if belief:
        _report_belief(scenario or "paperD-4cars", fmt, output, db)
        return
    if figure is not None or curves:
        _report_figure(figure, agent, curves, profile, output, fmt, db, episode)
        return
    if list_tables or table is None:
        t = Table(title="tables")
        t.add_column("option")
        t.add_column("title")
        t.add_column("scenario")
        for spec in TABLES.values():
            t.add_row(f"--table {spec.number}", spec.title, spec.scenario)
        for number, title in FIGURES.items():
            t.add_row(f"--figure {number}", title, "")
        t.add_row("--curves RUN...", "learning curves of train runs (metrics table)", "")
        t.add_row("--belief", "particle-filter intention accuracy by time since first seen",
                  "paperD-4cars")
        console.print(t)
        return
    try:
        if table not in TABLES:
            raise TramError(f"unknown table {table!r}", f"valid: {', '.join(TABLES)}")
        store = _open_store(db, create=False)
        labels = _paper_labels(experiments)
        result = build_outcome_table(store, TABLES[table], scenario=scenario, profile=profile,
                                     paper_labels=labels)
    except TramError as exc:
        _fail(exc)
    if not result.rows:
        err_console.print(f"no finished evaluation runs on scenario {result.scenario!r} in "
                          f"{store.url} (run `tram sweep smoke` or `tram sweep paperD` first)",
                          highlight=False)
        raise typer.Exit(1)
    if fmt is Fmt.terminal and output is None:
        console.print(to_rich(result, wide=wide))
        return
    text = (_terminal_text(to_rich(result, wide=wide), wide) if fmt is Fmt.terminal else
            {Fmt.md: to_markdown, Fmt.latex: to_latex, Fmt.csv: to_csv}[fmt](result))
    if output:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(text)
        console.print(f"wrote {output}")
    else:
        sys.stdout.write(text)


def _terminal_text(renderable, wide: bool = False) -> str:
    """`-f terminal -o FILE`: the text the terminal shows, plain (wide: unwrapped)."""
    from tram.report.render import to_text

    return to_text(renderable, 1000 if wide else console.width)


def _write_or_print(text: str, output: Path | None) -> None:
    if output:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(text)
        console.print(f"wrote {output}")
    else:
        sys.stdout.write(text)


def _report_belief(scenario: str, fmt, output, db) -> None:
    from tram.report.belief import belief_quality_frame
    from tram.report.render import compact_table

    try:
        if fmt in (Fmt.md, Fmt.latex):
            raise TramError(f"--belief has no {fmt.value} output", "use -f terminal or -f csv")
        store = _open_store(db, create=False)
        df = belief_quality_frame(store, scenario)
        if df.empty:
            raise TramError(f"no belief-agent evaluations on {scenario!r}",
                            "run `tram sweep paperD` (QMDP, QMDP-IE, QID, QPF) first")
    except TramError as exc:
        _fail(exc)
    if fmt is Fmt.csv:
        _write_or_print(df.to_csv(index=False), output)
        return
    t = compact_table(title=f"particle-filter intention estimate vs ground truth ({scenario}); "
                      "lower Brier / log loss is better", caption="age: seconds since the car "
                      "was first observed; count-weighted over evaluation runs", show_lines=False)
    for c in df.columns:
        t.add_column(c, justify="left" if c == "agent" else "right")
    for _, r in df.iterrows():
        t.add_row(*(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r))
    if output:
        _write_or_print(_terminal_text(t), output)
    else:
        console.print(t)


FIGURES = {
    "5": "Paper D Fig. 5: DQN without intention against traffic density (1-4 cars)",
    "6": "Paper D Fig. 6: one episode of a belief agent with the filter's intention bars",
    "8": "Paper D Fig. 8: QMDP-IE outcomes against zeta_threshold (no retraining)",
}


def _report_figure(figure, agent, curves, profile, output, fmt, db, episode=0) -> None:
    from tram.report import figures as F

    try:
        store = _open_store(db, create=False)
        if curves:
            df = F.curves_frame(store, curves)
            if df.empty:
                raise TramError("those runs have no metrics", "learning curves come from "
                                "train runs: list them with `tram runs --kind train`")
            path = F.figure_curves(df, output or Path("results") / "figures" / "curves.png")
            console.print(f"wrote {path}")
            return
        if figure not in FIGURES:
            raise TramError(f"unknown figure {figure!r}", f"valid: {', '.join(FIGURES)}")
        default = Path("results") / "figures" / f"figure{figure}.png"
        if figure == "6":
            path = F.figure_episode(store, agent or "qmdp", output or default, episode=episode)
            console.print(f"wrote {path}")
            return
        if figure == "5":
            agent = agent or "dqn"
            df, x, xlabel = F.density_frame(store, agent, profile), "n_cars", \
                "cars on the crossing lane (per 50 m)"
        else:
            agent = agent or "qmdp-ie"
            df, x, xlabel = F.threshold_frame(store, agent, profile=profile), \
                "zeta_threshold", "zeta_threshold"
        if df.empty:
            raise TramError(f"no finished evaluation runs of agent {agent!r} for figure "
                            f"{figure}", "run `tram sweep density` (Fig. 5) or `tram sweep "
                            "paperD` (Fig. 8) first, or pass --agent")
    except TramError as exc:
        _fail(exc)
    path = F.figure_outcomes(df, x, xlabel, output or default, f"{FIGURES[figure]}: {agent}")
    console.print(f"wrote {path}")
    numbers = path.with_suffix(".csv")
    df.to_csv(numbers, index=False)
    console.print(f"wrote {numbers} (the numbers behind the figure)")
    if fmt is Fmt.csv:
        sys.stdout.write(df.to_csv(index=False))
    else:
        from tram.report.render import compact_table

        t = compact_table(title=FIGURES[figure], show_lines=False,
                          caption="Wilson intervals and sd over seeds: in the CSV")
        shown = [x, "goal_pct", "safe_stop_pct", "collision_pct", "deadlock_pct",
                 "timeout_pct", "success_time_s"]
        # Headers on two lines, no wider than the numbers: 80 columns hold them whole.
        t.add_column(x.replace("_", "\n", 1))
        t.add_column("episodes\n(seeds)", justify="right")
        for c in shown[1:]:
            t.add_column(c.replace("_pct", "\n%").replace("_time_s", "\ntime s")
                         .replace("_", " "), justify="right")
        for _, r in df.iterrows():
            t.add_row(str(r[x]), f"{r['episodes']} ({r['seeds']})",
                      *(f"{r[c]:.2f}" for c in shown[1:]))
        console.print(t)


def _paper_labels(path: Path) -> dict[str, str]:
    """Agent name -> the thesis's row label, from experiments.toml when it is readable."""
    from tram.config import load_experiments

    try:
        file = load_experiments(path)
    except TramError:
        return {}
    return {a.name: a.paper_label for a in file.agents.values() if a.paper_label}


def _filter_runs(q, *, agent=None, scenario=None, status=None, kind=None, key=None,
                 experiment=None):
    """Narrow a select over runs by the filters `tram runs` and `tram forget` share."""
    from sqlalchemy import select

    from tram.store.models import Run, Sweep, SweepRun

    for col, val in ((Run.agent, agent), (Run.scenario, scenario), (Run.status, status),
                     (Run.kind, kind)):
        if val is not None:
            q = q.where(col == val)
    if key:
        q = q.where(Run.key.like(f"{key}%"))
    if experiment:
        q = q.where(Run.key.in_(select(SweepRun.run_key).join(Sweep, Sweep.id == SweepRun.sweep_id)
                                .where(Sweep.name == experiment)))
    return q


@app.command()
def runs(
    agent: Optional[str] = typer.Option(None, help="Filter by agent name"),
    scenario: Optional[str] = typer.Option(None, help="Filter by scenario"),
    status: Optional[Status] = typer.Option(None, help="Filter by status"),
    kind: Optional[str] = typer.Option(None, help="train or eval"),
    experiment: Optional[str] = typer.Option(None, help="Filter by the sweep that planned it"),
    limit: int = typer.Option(50, help="Show at most this many runs"),
    wide: bool = typer.Option(False, "--wide", help="Every column (longer keys, thresholds "
                              "as JSON, episodes, wall time, end time)"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
) -> None:
    """List runs in the database (newest first)."""
    from sqlalchemy import select

    from tram.store.models import Run

    try:
        store = _open_store(db, create=False)
    except TramError as exc:
        _fail(exc)
    q = _filter_runs(select(Run), agent=agent, scenario=scenario,
                     status=status.value if status else None, kind=kind, experiment=experiment)
    q = q.order_by(Run.ended_at.desc().nulls_last(), Run.key).limit(limit)
    with store.session() as s:
        found = list(s.scalars(q))
    console.print(_runs_table(found, store.url, wide))


def _runs_table(found, url: str, wide: bool) -> Table:
    """Default: what fits 80 columns whole (8-character keys, which `tram show` and
    `--key` accept as prefixes); wide: every column."""
    from tram.report.render import compact_table

    t = compact_table(title=f"runs ({url})", show_lines=False)
    cols = ["key", "kind", "status", "agent", "scenario", "seed"]
    show_thr = wide or any(r.thresholds for r in found)
    cols += ["thresholds"] * show_thr + (["episodes", "wall s", "ended"] if wide else [])
    for c in cols:
        t.add_column(c, no_wrap=c in ("key", "agent", "scenario", "ended"),
                     justify="right" if c in ("seed", "episodes", "wall s") else "left")
    for r in found:
        thr = r.thresholds or {}
        cells = [r.key[:12 if wide else 8], r.kind, r.status, r.agent, r.scenario, str(r.seed)]
        if show_thr:
            cells.append(json.dumps(thr) if wide and thr else
                         ", ".join(f"{k.removesuffix('_threshold')}={v:g}" for k, v in thr.items()))
        if wide:
            cells += [str((r.summary or {}).get("episodes", "")),
                      f"{r.wall_time_s:.1f}" if r.wall_time_s else "",
                      r.ended_at.strftime("%Y-%m-%d %H:%M") if r.ended_at else ""]
        t.add_row(*cells)
    return t


@app.command()
def forget(
    agent: Optional[str] = typer.Option(None, help="Only runs of this agent"),
    scenario: Optional[str] = typer.Option(None, help="Only runs on this scenario"),
    kind: Optional[str] = typer.Option(None, help="train or eval"),
    status: Optional[Status] = typer.Option(None, help="Only runs of this status"),
    key: Optional[str] = typer.Option(None, help="Only the run with this key prefix"),
    experiment: Optional[str] = typer.Option(None, help="Only runs planned by this experiment's "
                                             "sweeps"),
    yes: bool = typer.Option(False, "--yes", help="Delete; without it, only say what would go"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
) -> None:
    """Delete runs (and their episodes, metrics, checkpoints) so the next sweep redoes them,
    e.g. after a bug fix. Needs at least one filter."""
    from sqlalchemy import select

    from tram.store.models import Run

    try:
        if not any((agent, scenario, kind, status, key, experiment)):
            raise TramError("forget needs at least one filter",
                            "pass --agent, --scenario, --kind, --status, --key or --experiment")
        store = _open_store(db, create=False)
    except TramError as exc:
        _fail(exc)
    q = _filter_runs(select(Run.key), agent=agent, scenario=scenario,
                     status=status.value if status else None, kind=kind, key=key,
                     experiment=experiment)
    with store.session() as s:
        keys = list(s.scalars(q))
    if not yes:
        console.print(f"{len(keys)} runs match; rerun with --yes to delete them")
        return
    files = store.forget(keys)
    for f in files:
        Path(f).unlink(missing_ok=True)
    console.print(f"forgot {len(keys)} runs and {len(files)} checkpoint files; the next sweep "
                  "that plans them runs them again")


@app.command()
def show(run: str = typer.Argument(..., help="Run key or a unique prefix of it"),
         db: Optional[str] = typer.Option(None, "--db", help=DB_HELP)) -> None:
    """Show one run: its config, provenance, outcomes and checkpoint."""
    from sqlalchemy import func, select

    from tram.store.models import Checkpoint, Episode, Metric, Run

    try:
        store = _open_store(db, create=False)
        with store.session() as s:
            found = s.scalars(select(Run).where(Run.key.like(f"{run}%")).limit(2)).all()
            if len(found) != 1:
                raise TramError(f"{'no run' if not found else 'more than one run'} matches "
                                f"{run!r}", "pass a longer key prefix; list keys with `tram runs`")
            r = found[0]
            outcomes = dict(s.execute(select(Episode.outcome, func.count())
                                      .where(Episode.run_key == r.key)
                                      .group_by(Episode.outcome)).all())
            n_metrics = s.scalar(select(func.count()).where(Metric.run_key == r.key))
            cks = s.scalars(select(Checkpoint).where(Checkpoint.run_key == r.key)).all()
    except TramError as exc:
        _fail(exc)
    console.print(f"[bold]run {r.key}[/] ({r.kind}, {r.status})")
    for k in ("agent", "agent_kind", "scenario", "seed", "thresholds", "depends_on",
              "code_version", "code_dirty", "host", "attempts", "started_at", "ended_at",
              "wall_time_s"):
        console.print(f"  {k}: {getattr(r, k)}", highlight=False)
    console.print(f"  packages: {json.dumps(r.packages)}", highlight=False)
    if outcomes:
        n = sum(outcomes.values())
        console.print("  outcomes: " + ", ".join(f"{o} {c} ({100 * c / n:.1f} %)"
                                                 for o, c in sorted(outcomes.items())))
    if n_metrics:
        console.print(f"  metrics: {n_metrics} points")
    for ck in cks:
        console.print(f"  checkpoint: {store.artifact_path(ck.path)} sha256 {ck.sha256[:16]} "
                      f"({ck.bytes} bytes)", highlight=False)
    if r.summary:
        console.print(f"  summary: {json.dumps(r.summary)}", highlight=False)
    console.print("  config:")
    console.print_json(json.dumps(r.config))
    if r.error:
        console.print("[red]error:[/]")
        console.print(r.error, highlight=False, markup=False)


db_app = typer.Typer(no_args_is_help=True, help="The results database's schema.")
app.add_typer(db_app, name="db")


@db_app.command("upgrade")
def db_upgrade(db: Optional[str] = typer.Option(None, "--db", help=DB_HELP)) -> None:
    """Migrate the database to this tram's schema, keeping every row (every command also does
    this when it opens an older database)."""
    from tram.store import schema
    from tram.store.db import _engine, default_url

    url = db or default_url()
    engine = _engine(url)
    try:
        before, after = schema.upgrade(engine, url, create=True)
    except TramError as exc:
        _fail(exc)
    finally:
        engine.dispose()
    if before == after:
        console.print(f"{url}: schema version {schema.schema_version_of(after)}, up to date",
                      highlight=False)
    else:
        was = "new" if before is None else f"version {schema.schema_version_of(before)}"
        console.print(f"{url}: upgraded from {was} to schema version "
                      f"{schema.schema_version_of(after)}", highlight=False)


@db_app.command("current")
def db_current(db: Optional[str] = typer.Option(None, "--db", help=DB_HELP)) -> None:
    """Print the database's schema version and this tram's, without changing anything."""
    from tram.store import schema
    from tram.store.db import _engine, default_url

    url = db or default_url()
    engine = _engine(url)
    try:
        with engine.connect() as conn:
            rev = schema.database_revision(conn, url)
    except TramError as exc:
        _fail(exc)
    finally:
        engine.dispose()
    head = schema.schema_version_of(schema.head_revision())
    have = "none (empty)" if rev is None else schema.schema_version_of(rev)
    console.print(f"{url}: schema version {have}; this tram writes version {head}",
                  highlight=False)


if __name__ == "__main__":  # pragma: no cover
    app()
