"""The `tram` command line: plan and run sweeps, inspect runs, regenerate thesis tables."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import sys
import time
from enum import Enum
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from tram.errors import TramError

# Markdown help: a docstring paragraph reflows at any width (rich mode keeps its line breaks).
app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
    help="tram: learning when to drive in uncertain intersection scenarios.",
)
console = Console()
err_console = Console(stderr=True)

DB_HELP = "SQLAlchemy URL of the results database (default: $TRAM_DB or sqlite:///results/tram.db)"
ARTIFACTS_HELP = (
    "Artifact root (checkpoints) a database created now records; a server database needs one "
    "(default: $TRAM_ARTIFACTS; an SQLite file: checkpoints/ beside it)"
)
EXP_HELP = "Path of experiments.toml"


def _fail(exc: TramError) -> None:
    err_console.print(f"[bold red]error:[/] {exc.line()}", highlight=False, soft_wrap=True)
    raise typer.Exit(exc.exit_code)


def _machine_faults(fn):
    """Every command: an ordinary fault of the machine (a read-only database, a full disk)
    is one line naming the problem and the fix, exit 2, never a traceback."""

    @functools.wraps(fn)
    def command(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            from tram.store.db import default_url
            from tram.store.faults import fault_error

            known = fault_error(exc, kwargs.get("db") or default_url())
            if known is None or os.environ.get("TRAM_TRACEBACK"):
                raise
            _fail(known)

    return command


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
                from tram.store.db import default_url
                from tram.store.faults import fault_error

                if (known := fault_error(exc, kwargs.get("db") or default_url())) is not None:
                    _fail(known)
                if os.environ.get("TRAM_TRACEBACK"):
                    raise
                first = (str(exc).strip().splitlines() or [""])[0]
                _fail(
                    TramError(
                        f"cannot build the {what}: {type(exc).__name__}: {first}",
                        "a bug in tram, not in your input: rerun with TRAM_TRACEBACK=1 "
                        "for the traceback and report it",
                    )
                )

        return command

    return decorate


_OPEN_STORES: list = []


def _print_version(value: bool) -> None:
    if not value:
        return
    import tram
    from tram.runner.provenance import code_version

    sha, dirty = code_version()
    console.print(
        f"tram {tram.__version__} (code version {sha[:12]}{'+dirty' if dirty else ''})",
        highlight=False,
    )
    raise typer.Exit()


@app.callback()
def _main(
    ctx: typer.Context,
    version: bool = typer.Option(
        False,
        "--version",
        callback=_print_version,
        is_eager=True,
        help="Print the package version and the code version runs record, and exit",
    ),
) -> None:
    ctx.call_on_close(_close_stores)  # runs when the command ends, error or not


def _open_store(db: str | None, create: bool = False, artifacts: Path | None = None):
    """Open the results database; it is closed when the command ends, so its file is settled
    on disk (WAL checkpointed) then rather than whenever the garbage collector gets to it."""
    from tram.store import open_store

    store = open_store(db, create=create, artifacts=artifacts)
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


class ExecutorKind(str, Enum):
    local = "local"
    ray = "ray"


@app.command()
@_machine_faults
def sweep(
    name: str = typer.Argument(
        ..., help="Experiment name in experiments.toml (e.g. smoke, paperD)"
    ),
    profile: Optional[str] = typer.Option(
        None, "--profile", "-p", help="Budget profile (smoke, quick, paper)"
    ),
    workers: Optional[int] = typer.Option(
        None,
        "--workers",
        "-w",
        min=0,
        help="Worker processes (default: one per core; 0 = run in this process); "
        "with --executor ray: the most jobs at once (default: the cluster's CPUs)",
    ),
    executor: ExecutorKind = typer.Option(
        ExecutorKind.local,
        "--executor",
        help="Where jobs compute: a local process pool, or a Ray cluster (pip install 'tram[ray]'; "
        "every node mounts the artifact root at the same path)",
    ),
    address: Optional[str] = typer.Option(
        None,
        "--address",
        help="With --executor ray: the cluster, `auto` or HOST:PORT of its head "
        "(default: $RAY_ADDRESS, else a cluster started here, else a new local one)",
    ),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
    artifacts: Optional[Path] = typer.Option(None, "--artifacts", help=ARTIFACTS_HELP),
    experiments: Path = typer.Option(
        Path("experiments.toml"), "--experiments", "-e", help=EXP_HELP
    ),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the plan and exit"),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="Rerun failed jobs"),
    eval_batch: Optional[int] = typer.Option(
        None, "--eval-batch", help="Environments per evaluation batch"
    ),
    seed_group: Optional[int] = typer.Option(
        None,
        "--seed-group",
        min=1,
        help="Train up to N seeds of an agent in one execution "
        "where its kind can (default: the profile's seed_group)",
    ),
    snapshot_every: Optional[int] = typer.Option(
        None,
        "--snapshot-every",
        min=0,
        help="Env steps between resumable training snapshots "
        "(default: the profile's snapshot_every; 0 = none)",
    ),
    lease_timeout: float = typer.Option(
        120.0,
        "--lease-timeout",
        min=1.0,
        envvar="TRAM_LEASE_TIMEOUT",
        help="Seconds without a heartbeat after which another sweep's job is taken over",
    ),
) -> None:
    """Run every job of an experiment that is not done yet (resumable, idempotent).

    Several sweeps may run on one database at once: each job runs exactly once."""
    from tram.config import load_experiments
    from tram.runner.plan import plan

    on_ray = executor is ExecutorKind.ray
    if on_ray and workers == 0:
        _fail(
            TramError(
                "--workers 0 runs the jobs in this process", "leave it out with --executor ray"
            )
        )
    if address is not None and not on_ray:
        _fail(TramError("--address names a Ray cluster", "add --executor ray"))
    try:
        file = load_experiments(experiments)  # validated before the database is touched
        jobs = plan(file, name, profile)
        prof = file.profile(profile or file.experiment(name).profile)
        if dry_run:  # reads the database if there is one; never creates it
            from tram.errors import EmptyDatabase
            from tram.store.db import database_exists, default_url

            try:
                exists = database_exists(db or default_url())
                store = _open_store(db, create=False) if exists else None
            except EmptyDatabase:  # a server database with no tables yet: nothing done either
                store = None
        else:
            store = _open_store(db, create=True, artifacts=artifacts)
    except TramError as exc:
        _fail(exc)
    if dry_run:
        statuses = store.statuses(j.key for j in jobs) if store else {}
        _print_plan(jobs, statuses, name, prof.name)
        return
    _record_and_run(
        store,
        experiments,
        name,
        prof.name,
        jobs,
        (workers or 0) if on_ray else workers,  # Ray: 0 is no cap, as many as the cluster's CPUs
        eval_batch or prof.eval_batch,
        retry_failed,
        lease_timeout,
        seed_group=seed_group or prof.seed_group,
        snapshot_every=prof.snapshot_every if snapshot_every is None else snapshot_every,
        executor_kind=executor.value,
        address=address,
    )


def _record_and_run(
    store,
    experiments,
    name,
    profile,
    jobs,
    workers,
    eval_batch,
    retry_failed,
    lease_timeout,
    out=None,
    **run_options,
):
    """Record the sweep (experiment, profile, file hash, code version, its jobs and their
    dependencies), run what is not done with a progress bar and a summary on `out`, and exit
    130 if interrupted by Ctrl-C, 143 by SIGTERM, 1 if a job failed."""
    from tram.runner.provenance import code_version

    try:  # a job whose checkpoint is gone could only fail: refuse before claiming any
        store.require_checkpoints([d for j in jobs for d in j.dep_rows()], name)
    except TramError as exc:
        _fail(exc)
    sha = hashlib.sha256(experiments.read_bytes()).hexdigest()
    store.add_sweep(
        name,
        profile,
        sha,
        code_version()[0],
        [j.row() for j in jobs],
        deps=[d for j in jobs for d in j.dep_rows()],
    )
    n_workers = _cpu_count() if workers is None else max(workers, 0)
    try:
        summary = _run_with_progress(
            store, jobs, n_workers, eval_batch, retry_failed, lease_timeout, out=out, **run_options
        )
    except TramError as exc:  # no executor to run on (no Ray cluster): nothing was claimed
        _fail(exc)
    _print_summary(summary, store.url, out=out)
    if summary.interrupted:  # 128 + the signal's number, as a shell reports it
        raise typer.Exit(143 if summary.signal == "SIGTERM" else 130)
    if not summary.ok:
        raise typer.Exit(1)


def _run_with_progress(
    store,
    jobs,
    workers,
    eval_batch,
    retry_failed=False,
    lease_timeout=120.0,
    seed_group=1,
    out=None,
    snapshot_every=0,
    executor_kind="local",
    address=None,
):
    """Run `jobs` with a progress bar on `out` (default stdout; `tram eval` keeps stdout for
    its table)."""
    from tram.runner.coordinator import run_jobs

    state = {"running": 0, "episodes": 0, "env_steps": 0, "failed": 0, "t0": time.perf_counter()}
    # ETA from the scheduler's cost model (recorded wall times of earlier runs), not from
    # the rate of finished jobs: jobs differ in length by orders of magnitude.
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TextColumn("ETA ~{task.fields[eta]}"),
    ]
    with Progress(*columns, console=out or console, transient=False) as progress:
        task = progress.add_task("jobs", total=len(jobs), info="", eta="?")

        def refresh() -> None:
            dt = max(time.perf_counter() - state["t0"], 1e-9)
            info = (
                f"running {state['running']} · {state['episodes'] / dt:,.0f} episodes/s"
                f" · {state['env_steps'] / dt:,.0f} train steps/s"
                f" · failed {state['failed']}"
            )
            eta = state.get("eta")
            progress.update(task, info=info, eta="?" if eta is None else _duration(eta))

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
                    progress.console.print(
                        f"done {j.kind} {j.agent} / {j.scenario} seed {j.seed}{_job_axes(j, data)}"
                        f" ({data['result'].get('wall_time_s', 0):.1f} s)",
                        highlight=False,
                    )
                if name == "failed":
                    state["failed"] += 1
                    j = data["job"]
                    last = data["error"].strip().splitlines()[-1]
                    progress.console.print(
                        f"[red]failed[/] {j.kind} {j.agent} / {j.scenario} "
                        f"seed {j.seed} ({j.key[:12]}): {last}",
                        highlight=False,
                    )
            elif name in ("blocked", "done_elsewhere"):
                progress.advance(task)
            elif name == "lease_lost":
                progress.advance(task)
                progress.console.print(f"[yellow]lease lost[/] {data['error']}", highlight=False)
            elif name == "episodes":
                state["episodes"] += data["n"]
            elif name == "env_steps":
                state["env_steps"] += data["n"]
            elif name == "estimate":
                state["eta"] = data["seconds"]
            elif name == "interrupted":
                by = " by SIGTERM" if data.get("signal") == "SIGTERM" else ""
                progress.console.print(
                    f"[yellow]interrupted{by}: unfinished jobs stay pending; "
                    "rerun the same command to resume[/]"
                )
            refresh()

        return run_jobs(
            store,
            jobs,
            workers=workers,
            eval_batch=eval_batch,
            retry_failed=retry_failed,
            lease_timeout_s=lease_timeout,
            group_size=seed_group,
            snapshot_every=snapshot_every,
            events=events,
            executor_kind=executor_kind,
            address=address,
        )


def _job_axes(job, data: dict) -> str:
    """` c_v<0.2, ood_speed=20`: what tells a job's progress line from its siblings'."""
    from tram.report.labels import threshold_label

    over = (getattr(job, "config", None) or {}).get("eval_overrides") or {}
    words = [
        threshold_label(job.thresholds, _resolved(data.get("result")), short=True),
        *(f"{k}={v:g}" for k, v in sorted(over.items())),
    ]
    return "".join(f", {w}" for w in words if w).replace(", ", " ", 1)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _print_plan(jobs, statuses, name: str, profile: str) -> None:
    from collections import Counter

    counts: Counter = Counter()
    for j in jobs:
        counts[(j.agent, j.scenario, j.kind, statuses.get(j.key, "new"))] += 1
    t = Table(title=f"plan: experiment {name}, profile {profile} ({len(jobs)} jobs)")
    for c in ("agent", "scenario", "kind", "done", "pending", "failed", "running"):
        t.add_column(
            c, justify="right" if c in ("done", "pending", "failed", "running") else "left"
        )
    keys = sorted({k[:3] for k in counts})
    for agent, scen, kind in keys:
        get = lambda s, a=agent, sc=scen, k=kind: counts[(a, sc, k, s)]
        t.add_row(
            agent,
            scen,
            kind,
            str(get("done")),
            str(get("pending") + get("new")),
            str(get("failed")),
            str(get("running")),
        )
    from tram.contract.agents import agent_kinds

    kinds = agent_kinds()
    online = sorted(
        {j.agent for j in jobs if j.agent_kind in kinds and not kinds[j.agent_kind].evaluates}
    )
    if online:  # their train rows are their results
        t.caption = f"learning online, the training is the result (no eval): {', '.join(online)}"
    console.print(t)


def _print_summary(summary, url: str, out=None) -> None:
    elsewhere = (
        f", {summary.done_elsewhere} done by another sweep meanwhile"
        if summary.done_elsewhere
        else ""
    )
    (out or console).print(
        f"{summary.total} jobs: {summary.already_done} already done, {summary.ran} ran"
        f"{elsewhere}, "
        f"{len(summary.failed)} failed, {len(summary.blocked)} blocked by failed "
        f"dependencies, {summary.skipped_failed} failed earlier (not retried) · {url}",
        highlight=False,
    )
    if summary.failed or summary.skipped_failed:
        err_console.print(
            "some jobs failed: inspect with `tram runs --status failed` and "
            "`tram show RUN`; rerun them with `--retry-failed`",
            highlight=False,
        )


class Status(str, Enum):
    pending = "pending"
    running = "running"
    done = "done"
    failed = "failed"


# The choices in the help text, not the metavar: a narrow metavar column cut them mid-word.
STATUS_HELP = "Only runs of this status: " + ", ".join(s.value for s in Status)


class Fmt(str, Enum):
    terminal = "terminal"
    md = "md"
    latex = "latex"
    csv = "csv"


@app.command()
@_machine_faults
@_one_line_errors("report")
def report(
    table: Optional[str] = typer.Option(
        None, "--table", "-t", help="Table number of --paper's paper (3), or an id (D3)"
    ),
    figure: Optional[str] = typer.Option(
        None, "--figure", help="Figure number of --paper's paper (5), or an id (D8)"
    ),
    paper: str = typer.Option("D", "--paper", help="Paper of --table / --figure (default D)"),
    list_tables: bool = typer.Option(
        False, "--list", help="List the tables and figures tram can regenerate"
    ),
    experiment: Optional[str] = typer.Option(
        None,
        "--experiment",
        "-x",
        help="Build from this experiment's plan (default: the experiment that defines the report)",
    ),
    profile: Optional[str] = typer.Option(
        None, "--profile", "-p", help="Profile of that plan (default: the experiment's)"
    ),
    fmt: Fmt = typer.Option(Fmt.terminal, "--format", "-f", help="Output format"),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write to this file"),
    wide: bool = typer.Option(
        False,
        "--wide",
        help="Every column (the default fits 80 columns: the thesis table's columns)",
    ),
    scenario: Optional[str] = typer.Option(
        None, "--scenario", help="Override the report's scenario"
    ),
    agent: Optional[str] = typer.Option(
        None, "--agent", help="Agent to plot (defaults: Fig. 5 dqn, 6 qmdp, 8 qmdp-ie)"
    ),
    episode: int = typer.Option(0, "--episode", help="Evaluation episode drawn by --figure 6"),
    belief: bool = typer.Option(
        False,
        "--belief",
        help="Particle-filter quality: intention "
        "Brier score, log loss, accuracy by time since first seen",
    ),
    curves: Optional[list[str]] = typer.Option(
        None, "--curves", help="Plot learning curves of these train runs"
    ),
    all_reports: bool = typer.Option(
        False,
        "--all",
        help="Every table and figure into --out: index.html, report.md, the figures' PNGs "
        "(default --experiment: thesis)",
    ),
    out: Path = typer.Option(Path("results") / "report", "--out", help="Folder of --all's report"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
    experiments: Path = typer.Option(
        Path("experiments.toml"), "--experiments", "-e", help=EXP_HELP
    ),
) -> None:
    """Regenerate a thesis table or figure from the database, beside the paper's values.

    Built from the runs of one experiment's plan, with intervals. `--table 3` is Paper D's
    Table 3 (`--paper D`); `--all --out DIR` writes every one into one HTML page."""
    from tram.report.registry import find_report

    if all_reports:
        _report_all(experiments, experiment or "thesis", profile, db, out)
        return
    if curves:
        _report_curves(curves, output, db, fmt)
        return
    if belief:
        _report_belief(
            scenario or "paperD-4cars", fmt, output, db, experiments, experiment, profile
        )
        return
    if list_tables or (table is None and figure is None):
        _print_report_list()
        return
    try:
        if table is not None and figure is not None:
            raise TramError("pass --table or --figure, not both")
        spec = find_report(
            paper,
            "table" if table is not None else "figure",
            table if table is not None else figure,
        )
        if spec.kind == "figure" and output is not None:
            _check_figure_suffix(output)
        ctx = _report_context(
            experiments,
            experiment or spec.experiment,
            profile,
            db,
            scenario=scenario,
            agent=agent,
            episode=episode,
            output=output,
        )
        planned = list(dict.fromkeys(j.agent for j in ctx.jobs))  # its includes' too
        if agent is not None and agent not in planned:
            raise TramError(
                f"experiment {ctx.experiment!r} has no agent {agent!r}",
                f"pass --agent one of {', '.join(planned)}, or another --experiment",
            )
        result = spec.build(ctx)
    except TramError as exc:
        _fail(exc)
    if spec.kind == "table":
        _emit_table(result, ctx, fmt, output, wide)
    else:
        _emit_figure(spec, result, fmt)


def _report_context(experiments: Path, experiment: str, profile: str | None, db, **options):
    """The plan of `experiment` under `profile` (default: its own) and the database."""
    from tram.config import load_experiments
    from tram.report.registry import ReportContext
    from tram.runner.plan import plan

    file = load_experiments(experiments)
    prof = file.profile(profile or file.experiment(experiment).profile).name
    jobs = plan(file, experiment, prof)
    store = _open_store(db, create=False)
    return ReportContext(
        store=store, experiments=file, experiment=experiment, profile=prof, jobs=jobs, **options
    )


def _report_all(experiments: Path, experiment: str, profile: str | None, db, out: Path) -> None:
    """`tram report --all`: every registered report into one page (tram.report.site)."""
    from tram.config import load_experiments
    from tram.report.site import write_site

    try:
        file = load_experiments(experiments)
        file.profile(profile or file.experiment(experiment).profile)  # one line if unknown
        if out.exists() and not out.is_dir():
            raise TramError(f"--out {out} is a file", "pass a folder for index.html and the rest")
        store = _open_store(db, create=False)
    except TramError as exc:
        _fail(exc)
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn()]
    with Progress(*columns, TimeElapsedColumn(), console=console) as bar:
        task = bar.add_task("reports", total=None)

        def step(name: str, done: int, total: int) -> None:
            bar.update(task, description=f"report {name}", completed=done, total=total)

        site = write_site(store, file, experiment, profile, out, progress=step)
        bar.update(task, description="reports", completed=len(site.sections))
    if site.not_shown:  # each with its reason in the page's "Not shown" list
        ids = ", ".join(f"{sec.spec.kind} {sec.spec.id}" for sec in site.not_shown)
        console.print(f"[yellow]not shown[/] (reasons in the report): {ids}", highlight=False)
    shown = len(site.sections) - len(site.not_shown)
    console.print(
        f"{shown} of {len(site.sections)} reports shown; {site.runs[site.experiment].line()} "
        f"· wrote {site.index} and {site.markdown}",
        highlight=False,
    )


def _print_report_list() -> None:
    from tram.report.registry import reports
    from tram.report.render import compact_table

    t = compact_table(
        title="tram report --table N | --figure N [--paper X] [--experiment E]", show_lines=False
    )
    for c in ("id", "option", "title", "experiment"):
        t.add_column(c)
    paper = None
    for r in reports():
        if r.paper != paper:
            if paper is not None:
                t.add_section()
            paper = r.paper
            t.add_row(f"[bold]Paper {paper}[/]", "", "", "")
        option = ("" if r.paper == "D" else f"--paper {r.paper} ") + f"--{r.kind} {r.number}"
        t.add_row(r.id, option, r.title, r.experiment)
    t.add_section()
    t.add_row("[bold]other[/]", "", "", "")
    t.add_row("", "--curves A --curves B", "learning curves of train runs (metrics table)", "")
    t.add_row(
        "", "--belief", "particle-filter intention accuracy by time since first seen", "paperD"
    )
    console.print(t)


FIGURE_SUFFIXES = (".png", ".pdf")


def _check_figure_suffix(output: Path) -> None:
    if output.suffix.lower() not in FIGURE_SUFFIXES:
        raise TramError(
            f"--output {output}: a figure is written as {' or '.join(FIGURE_SUFFIXES)}",
            f"end the path in {' or '.join(FIGURE_SUFFIXES)}; the numbers go to a .csv beside it",
        )


def _emit_table(result, ctx, fmt, output, wide: bool = False) -> None:
    """An OutcomeTable or a FrameTable (any other numbers), in every format."""
    from tram.report.render import to_csv, to_latex, to_markdown, to_rich
    from tram.report.tables import FrameTable

    framed = isinstance(result, FrameTable)
    if framed and result.frame.empty:
        err_console.print(
            f"no rows: {result.title} has no finished runs of experiment {ctx.experiment!r} "
            f"(profile {ctx.profile}) in {ctx.store.url} (run `tram sweep {ctx.experiment} "
            f"--profile {ctx.profile}` first, or pick another --experiment)",
            highlight=False,
        )
        raise typer.Exit(1)
    scenarios = list(dict.fromkeys(j.scenario for j in ctx.jobs))  # its includes' too
    if not framed and not result.rows and result.scenario not in scenarios:
        having = sorted(
            n for n, e in ctx.experiments.experiments.items() if result.scenario in e.scenarios
        )
        raise TramError(
            f"experiment {ctx.experiment!r} has no scenario {result.scenario!r} "
            f"(its scenarios: {', '.join(scenarios)})",
            f"pass --experiment {' or '.join(having)}"
            if having
            else "add that scenario to an experiment of experiments.toml",
        )
    if not framed and not result.rows:
        err_console.print(
            f"no finished evaluation runs of experiment {ctx.experiment!r} "
            f"(profile {ctx.profile}) on scenario {result.scenario!r} in "
            f"{ctx.store.url} (run `tram sweep {ctx.experiment} --profile "
            f"{ctx.profile}` first, or pick another --experiment)",
            highlight=False,
        )
        raise typer.Exit(1)
    # Said under every table: rows come from this plan's runs only (never an older config's).
    notes = [
        f"runs of experiment {ctx.experiment}'s plan (profile {ctx.profile}) only",
        *result.notes,
    ]
    values = None if framed else _values_table(result)
    if fmt is Fmt.terminal and output is None:
        console.print(to_rich(result, wide=wide))
        if values is not None:
            console.print(values)
        for note in notes:
            console.print(note, highlight=False)
        return
    if fmt is Fmt.terminal:
        text = _terminal_text(to_rich(result, wide=wide), wide)
        if values is not None:
            text += _terminal_text(values, wide)
        text += "".join(f"{n}\n" for n in notes)
    elif fmt is Fmt.csv:
        text = to_csv(result)
        for note in result.notes:  # a CSV holds rows only: notes go to stderr
            err_console.print(f"note: {note}", highlight=False)
    elif fmt is Fmt.latex:
        text = to_latex(result) + "".join(f"% {n}\n" for n in notes)
    else:
        text = to_markdown(result) + "".join(f"\n_{n}_\n" for n in notes)
    _write_or_print(text, output)


def _values_table(result):
    """Extra per-episode values (Episode.values) of the rows, where the env or agent reports
    any: mean ±sd over seeds, and for 0/1 values the share with its Wilson interval."""
    from tram.report.labels import threshold_label
    from tram.report.render import compact_table

    rows = [(r, name, v) for r in result.rows for name, v in sorted(r.values.items())]
    if not rows:
        return None
    t = compact_table(
        title="per-episode values",
        show_lines=False,
        caption="share: % of episodes where the value is 1 [Wilson 95 %]",
    )
    for c in ("agent", "thresholds", "value", "mean", "share %", "episodes"):
        t.add_column(c, justify="left" if c in ("agent", "thresholds", "value") else "right")
    for r, name, v in rows:
        sd = "" if v.seed_sd != v.seed_sd else f" ±{v.seed_sd:.3g}"  # NaN: one seed
        share = (
            f"{v.share.value:.2f} [{v.share.lo:.1f}, {v.share.hi:.1f}]"
            if v.share is not None
            else ""
        )
        thr = threshold_label(r.thresholds, r.resolved, short=True)
        t.add_row(r.agent, thr, name, f"{v.mean:.4g}{sd}", share, str(v.n))
    return t


def _terminal_text(renderable, wide: bool = False, width: int | None = None) -> str:
    """`-f terminal -o FILE`: the text the terminal shows, plain (wide: unwrapped)."""
    from tram.report.render import to_text

    return to_text(renderable, width or (1000 if wide else console.width))


def _write_or_print(text: str, output: Path | None) -> None:
    if output:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(text)
        console.print(f"wrote {output}")
    else:
        sys.stdout.write(text)


def _report_belief(scenario: str, fmt, output, db, experiments, experiment, profile) -> None:
    from tram.report.paper_d.belief import belief_quality_frame
    from tram.report.render import compact_table

    try:
        if fmt in (Fmt.md, Fmt.latex):
            raise TramError(f"--belief has no {fmt.value} output", "use -f terminal or -f csv")
        ctx = _report_context(experiments, experiment or "paperD", profile, db)
        df = belief_quality_frame(ctx.store, scenario, run_keys=ctx.eval_keys(scenario))
        if df.empty:
            raise TramError(
                f"no belief-agent evaluations of experiment {ctx.experiment!r} "
                f"(profile {ctx.profile}) on {scenario!r}",
                f"run `tram sweep {ctx.experiment}` (QMDP, QMDP-IE, QID, QPF) "
                "first, or pick another --experiment",
            )
    except TramError as exc:
        _fail(exc)
    if fmt is Fmt.csv:
        _write_or_print(df.to_csv(index=False), output)
        return
    t = compact_table(
        title=f"particle-filter intention estimate vs ground truth ({scenario}); "
        "lower Brier / log loss is better",
        caption="age: seconds since the car "
        "was first observed; count-weighted over evaluation runs",
        show_lines=False,
    )
    for c in df.columns:
        t.add_column(c, justify="left" if c == "agent" else "right")
    for _, r in df.iterrows():
        t.add_row(*(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r))
    if output:
        _write_or_print(_terminal_text(t), output)
    else:
        console.print(t)


def _report_curves(curves, output, db, fmt=None) -> None:
    """The figure, and the numbers behind it in a CSV beside it (its step column named after
    the runs' metric unit: env_steps or episodes); `-f csv` also prints them."""
    from tram.report import curves as C

    try:
        if output is not None:
            _check_figure_suffix(output)
        store = _open_store(db, create=False)
        df = C.curves_frame(store, curves)
        if df.empty:
            raise TramError(
                "those runs have no metrics",
                "learning curves come from train runs: list them with `tram runs --kind train`",
            )
    except TramError as exc:
        _fail(exc)
    path = C.figure_curves(df, output or Path("results") / "figures" / "curves.png")
    console.print(f"wrote {path}")
    numbers = C.curves_csv_frame(df)
    numbers.to_csv(path.with_suffix(".csv"), index=False)
    console.print(f"wrote {path.with_suffix('.csv')} (the numbers behind the figure)")
    if fmt is Fmt.csv:
        sys.stdout.write(numbers.to_csv(index=False))


def _emit_figure(spec, result, fmt) -> None:
    """A figure's file, then the numbers behind it (CSV beside it, and a table or CSV out)."""
    console.print(f"wrote {result.path}")
    df = result.frame
    if df is None:  # an illustration (Fig. 6) has no numbers
        return
    x = result.x
    numbers = result.path.with_suffix(".csv")
    df.to_csv(numbers, index=False)
    console.print(f"wrote {numbers} (the numbers behind the figure)")
    if fmt is Fmt.csv:
        sys.stdout.write(df.to_csv(index=False))
        return
    from tram.report.render import compact_table

    t = compact_table(
        title=spec.title, show_lines=False, caption="Wilson intervals and sd over seeds: in the CSV"
    )
    if getattr(result, "shown", ()):  # the figure names its columns (e.g. Paper C's curves)
        last = df.tail(20)  # per-step frames run long: their end (e.g. before a collision)
        t.caption = (
            "every column"
            + (f" and all {len(df)} rows" if len(last) < len(df) else "")
            + ": in the CSV"
        )
        for c in (x, *result.shown):
            t.add_column(c.replace("_", "\n", 1), justify="left" if c == x else "right")
        fmt_cell = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)
        for _, r in last.iterrows():
            t.add_row(*(fmt_cell(r[c]) for c in (x, *result.shown)))
        console.print(t)
        return
    shown = [*(c for c in df.columns if c.endswith("_pct")), "success_time_s"]
    # Headers on two lines, no wider than the numbers: 80 columns hold them whole.
    t.add_column(x.replace("_", "\n", 1))
    t.add_column("episodes\n(seeds)", justify="right")
    for c in shown:
        t.add_column(
            c.replace("_pct", "\n%").replace("_time_s", "\ntime s").replace("_", " "),
            justify="right",
        )
    for _, r in df.iterrows():
        t.add_row(str(r[x]), f"{r['episodes']} ({r['seeds']})", *(f"{r[c]:.2f}" for c in shown))
    console.print(t)


@app.command("eval")
@_machine_faults
@_one_line_errors("evaluation")
def eval_cmd(
    ood_speed: Optional[list[str]] = typer.Option(
        None,
        "--ood-speed",
        help="Every surrounding vehicle's desired speed, m/s: a value (20), "
        "a list (10,15,20) or a range lo:hi[:step] with its end included (10:20:2 = 10, 12, "
        "..., 20); the env kind's `ood_speed` override",
    ),
    override: Optional[list[str]] = typer.Option(
        None,
        "--override",
        help="Any evaluation override of the env kind, NAME=VALUES "
        "(--ood-speed 20 = --override ood_speed=20)",
    ),
    experiment: str = typer.Option(
        "paperC", "--experiment", "-x", help="Experiment whose trained agents are evaluated"
    ),
    profile: Optional[str] = typer.Option(
        None, "--profile", "-p", help="Profile of its plan (default: the experiment's)"
    ),
    agent: Optional[list[str]] = typer.Option(
        None, "--agent", "-a", help="Only these agents (repeatable)"
    ),
    scenario: Optional[list[str]] = typer.Option(
        None, "--scenario", help="Only these scenarios (repeatable)"
    ),
    cv_safe: Optional[list[str]] = typer.Option(
        None,
        "--cv-safe",
        help="Values of the c_v_safe threshold axis (e.g. 0.1,0.2,inf,auto; inf: "
        "no criterion; auto[:P]: the P-th (default 99th) percentile of each checkpoint's "
        "in-distribution c_v), replacing the experiment's",
    ),
    threshold: Optional[list[str]] = typer.Option(
        None,
        "--threshold",
        help="Values of any threshold axis, AXIS=VALUES (e.g. zeta_threshold=0.5,0.9)",
    ),
    episodes: Optional[int] = typer.Option(
        None, "--episodes", "-n", help="Episodes per run (default: the profile's)"
    ),
    workers: Optional[int] = typer.Option(
        None,
        "--workers",
        "-w",
        min=0,
        help="Worker processes (default: one per core; 0 = run in this process)",
    ),
    eval_batch: Optional[int] = typer.Option(
        None, "--eval-batch", help="Environments per evaluation batch"
    ),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="Rerun failed evaluations"),
    lease_timeout: float = typer.Option(
        120.0,
        "--lease-timeout",
        min=1.0,
        envvar="TRAM_LEASE_TIMEOUT",
        help="Seconds without a heartbeat after which another process's job is taken over",
    ),
    fmt: Fmt = typer.Option(Fmt.terminal, "--format", "-f", help="Output format"),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write to this file"),
    wide: bool = typer.Option(
        False,
        "--wide",
        help="Also the means of continuous per-episode values (the default fits 80 columns)",
    ),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
    experiments: Path = typer.Option(
        Path("experiments.toml"), "--experiments", "-e", help=EXP_HELP
    ),
) -> None:
    """Evaluate trained agents out of distribution, e.g. `tram eval --ood-speed 20`.

    Paper C Fig. 7: outcome rates and fallback use per agent, speed and threshold, each with
    its Wilson interval. Evaluations are stored runs: a second call recomputes nothing.

    Paper D's `--ood-speed` sets the other cars' desired speed only: they start at 2-7 m/s and
    accelerate at 0.73 m/s^2, so even 20 barely changes outcomes (docs/assumptions.md)."""
    from tram.config import load_experiments
    from tram.report import eval_table as E
    from tram.runner import evaluate_plan as P

    try:
        overrides: dict[str, tuple[float, ...]] = {}
        if ood_speed:
            overrides["ood_speed"] = tuple(
                v for t in ood_speed for v in P.parse_values(t, "--ood-speed")
            )
        for text in override or ():
            name, values = P.parse_assignment(text, "--override")
            overrides[name] = overrides.get(name, ()) + values
        thresholds: dict[str, tuple[float, ...]] = {}
        if cv_safe:
            thresholds["c_v_safe"] = tuple(
                v for t in cv_safe for v in P.parse_thresholds(t, "--cv-safe")
            )
        for text in threshold or ():
            name, values = P.parse_assignment(text, "--threshold", inf=True)
            thresholds[name] = thresholds.get(name, ()) + values
        file = load_experiments(experiments)  # everything is checked before the database
        request = P.EvalRequest(
            experiment=experiment,
            profile=profile,
            overrides={k: tuple(dict.fromkeys(v)) for k, v in overrides.items()},
            agents=tuple(agent or ()),
            scenarios=tuple(scenario or ()),
            thresholds={k: tuple(dict.fromkeys(v)) for k, v in thresholds.items()},
            episodes=episodes,
        )
        ev = P.plan_eval(file, request)
        store = _open_store(db, create=False)
        missing = ev.missing_trainings(store.statuses(ev.trainings))
        if missing:
            names = sorted({j.agent for j in missing})
            cmd = f"tram sweep {ev.experiment}" + (f" --profile {ev.profile}" if profile else "")
            raise TramError(
                f"no trained agent {', '.join(map(repr, names))} of experiment "
                f"'{ev.experiment}' (profile {ev.profile}) in {store.url}: "
                f"{len(missing)} of {len(ev.trainings)} training runs not done",
                f"run `{cmd}` first",
            )
    except TramError as exc:
        _fail(exc)
    _record_and_run(
        store,
        experiments,
        ev.experiment,
        ev.profile,
        ev.jobs + ev.references,  # references: the AUROC's in-distribution runs
        workers,
        eval_batch or ev.eval_batch,
        retry_failed,
        lease_timeout,
        out=err_console,  # stdout holds the table alone
    )
    table = E.build_eval_table(store, ev)
    if fmt is Fmt.terminal and output is None:
        console.print(E.to_rich(table, wide=wide))
        return
    render = {
        Fmt.terminal: lambda t: _terminal_text(E.to_rich(t, wide=wide), wide),
        Fmt.md: E.to_markdown,
        Fmt.latex: E.to_latex,
        Fmt.csv: E.to_csv,
    }[fmt]
    _write_or_print(render(table), output)


def _key_prefix(key: str) -> str:
    """A run key prefix is lower-case hex: anything else (`_`, `%`) would match as a pattern."""
    prefix = key.strip().lower()
    if not re.fullmatch(r"[0-9a-f]{1,64}", prefix):
        raise TramError(
            f"{key!r} is not a run key prefix (run keys are hexadecimal sha256 digests)",
            "pass the first characters of a key as `tram runs` lists them, e.g. 3f9a1c2e",
        )
    return prefix


def _filter_runs(
    q, *, agent=None, scenario=None, status=None, kind=None, key=None, experiment=None
):
    """Narrow a select over runs by the filters `tram runs` and `tram forget` share."""
    from sqlalchemy import select

    from tram.store.models import Run, Sweep, SweepRun

    for col, val in (
        (Run.agent, agent),
        (Run.scenario, scenario),
        (Run.status, status),
        (Run.kind, kind),
    ):
        if val is not None:
            q = q.where(col == val)
    if key:
        q = q.where(Run.key.startswith(_key_prefix(key), autoescape=True))
    if experiment:
        q = q.where(
            Run.key.in_(
                select(SweepRun.run_key)
                .join(Sweep, Sweep.id == SweepRun.sweep_id)
                .where(Sweep.name == experiment)
            )
        )
    return q


@app.command()
@_machine_faults
def runs(
    agent: Optional[str] = typer.Option(None, help="Filter by agent name"),
    scenario: Optional[str] = typer.Option(None, help="Filter by scenario"),
    status: Optional[Status] = typer.Option(None, metavar="STATUS", help=STATUS_HELP),
    kind: Optional[str] = typer.Option(None, help="train or eval"),
    experiment: Optional[str] = typer.Option(None, help="Filter by the sweep that planned it"),
    limit: int = typer.Option(50, help="Show at most this many runs"),
    wide: bool = typer.Option(
        False,
        "--wide",
        help="Every column (longer keys, thresholds as JSON, episodes, wall time, end time)",
    ),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
) -> None:
    """List runs in the database (newest first)."""
    from sqlalchemy import select

    from tram.store.models import Run

    try:
        _check_kind(kind)
        store = _open_store(db, create=False)
    except TramError as exc:
        _fail(exc)
    q = _filter_runs(
        select(Run),
        agent=agent,
        scenario=scenario,
        status=status.value if status else None,
        kind=kind,
        experiment=experiment,
    )
    q = q.order_by(Run.ended_at.desc().nulls_last(), Run.key).limit(limit)
    with store.session() as s:
        found = list(s.scalars(q))
    t = _runs_table(found, store.url, wide)
    # --wide: every cell whole on one line, past the terminal's width if need be
    need = console.measure(t, options=console.options.update_width(10_000)).maximum
    if wide and need > console.width:  # console.print caps at the terminal's width
        sys.stdout.write(_terminal_text(t, width=need))
        return
    console.print(t)


def _resolved(summary) -> dict:
    """A run's auto thresholds as resolved (its summary): name -> [value]."""
    got = (summary or {}).get("resolved_thresholds") or {}
    return {k: [float(v)] for k, v in got.items()}


def _runs_table(found, url: str, wide: bool) -> Table:
    """Default: what fits 80 columns whole (8-character keys, which `tram show` and
    `--key` accept as prefixes); wide: every column."""
    from tram.report.labels import threshold_label
    from tram.report.render import compact_table

    t = compact_table(title=f"runs ({url})", show_lines=False)
    cols = ["key", "kind", "status", "agent", "scenario", "seed"]
    show_thr = wide or any(r.thresholds for r in found)
    cols += ["thresholds"] * show_thr + (["episodes", "wall s", "ended"] if wide else [])
    for c in cols:
        t.add_column(
            c,
            no_wrap=wide or c in ("key", "agent", "scenario", "ended"),
            justify="right" if c in ("seed", "episodes", "wall s") else "left",
        )
    for r in found:
        thr = r.thresholds or {}
        cells = [r.key[: 12 if wide else 8], r.kind, r.status, r.agent, r.scenario, str(r.seed)]
        if show_thr:
            cells.append(
                json.dumps(thr)
                if wide and thr
                else threshold_label(thr, _resolved(r.summary), short=True)
            )
        if wide:
            cells += [
                str((r.summary or {}).get("episodes", "")),
                f"{r.wall_time_s:.1f}" if r.wall_time_s else "",
                r.ended_at.strftime("%Y-%m-%d %H:%M") if r.ended_at else "",
            ]
        t.add_row(*cells)
    return t


@app.command()
@_machine_faults
def forget(
    agent: Optional[str] = typer.Option(None, help="Only runs of this agent"),
    scenario: Optional[str] = typer.Option(None, help="Only runs on this scenario"),
    kind: Optional[str] = typer.Option(None, help="train or eval"),
    status: Optional[Status] = typer.Option(None, metavar="STATUS", help=STATUS_HELP),
    key: Optional[str] = typer.Option(None, help="Only the run with this key prefix"),
    experiment: Optional[str] = typer.Option(
        None, help="Only runs planned by this experiment's sweeps"
    ),
    yes: bool = typer.Option(False, "--yes", help="Delete; without it, only say what would go"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
) -> None:
    """Delete runs with their episodes, metrics and checkpoints, so a sweep redoes them.

    E.g. after a bug fix. Needs at least one filter."""
    from sqlalchemy import select

    from tram.store.models import Run

    try:
        if not any((agent, scenario, kind, status, key, experiment)):
            raise TramError(
                "forget needs at least one filter",
                "pass --agent, --scenario, --kind, --status, --key or --experiment",
            )
        _check_kind(kind)
        if key is not None:
            _key_prefix(key)
        store = _open_store(db, create=False)
    except TramError as exc:
        _fail(exc)
    q = _filter_runs(
        select(Run.key),
        agent=agent,
        scenario=scenario,
        status=status.value if status else None,
        kind=kind,
        key=key,
        experiment=experiment,
    )
    with store.session() as s:
        keys = list(s.scalars(q))
    if not keys:
        console.print(f"no run matches those filters in {store.url}; nothing to forget")
        return
    # Evaluations of forgotten weights go too, or the next sweep would retrain and keep them.
    dependents = store.dependents(keys)
    also = f" and {_n(len(dependents), 'run')} that depend on them" if dependents else ""
    if not yes:
        console.print(_forget_preview(store, keys + dependents))
        console.print(
            f"{_n(len(keys), 'run')} match{'es' if len(keys) == 1 else ''}{also}; "
            "rerun with --yes to delete them"
        )
        return
    from tram.store.artifacts import remove_artifact

    files = store.forget(keys + dependents)
    for f in files:
        remove_artifact(f)  # a file, or a directory (shutil.rmtree)
    console.print(
        f"forgot {_n(len(keys), 'run')}{also} and {_n(len(files), 'checkpoint file')}; "
        "the next sweep that plans them runs them again"
    )


def _forget_preview(store, keys: list[str]) -> Table:
    """What `forget --yes` would delete: runs per experiment, agent, kind and status, with
    their episodes and checkpoint files."""
    from sqlalchemy import func, select

    from tram.report.render import compact_table
    from tram.store.models import Checkpoint, Episode, Run, Sweep, SweepRun

    groups: dict[tuple, list[int]] = {}
    with store.session() as s:
        for chunk in (keys[i : i + 500] for i in range(0, len(keys), 500)):
            planned: dict[str, set[str]] = {}
            for k, name in s.execute(
                select(SweepRun.run_key, Sweep.name)
                .join(Sweep, Sweep.id == SweepRun.sweep_id)
                .where(SweepRun.run_key.in_(chunk))
            ):
                planned.setdefault(k, set()).add(name)
            episodes = dict(
                s.execute(
                    select(Episode.run_key, func.count())
                    .where(Episode.run_key.in_(chunk))
                    .group_by(Episode.run_key)
                ).all()
            )
            files = dict(
                s.execute(
                    select(Checkpoint.run_key, func.count())
                    .where(Checkpoint.run_key.in_(chunk))
                    .group_by(Checkpoint.run_key)
                ).all()
            )
            for r in s.execute(
                select(Run.key, Run.agent, Run.kind, Run.status).where(Run.key.in_(chunk))
            ):
                exps = ", ".join(sorted(planned.get(r.key, ()))) or "(none)"
                g = groups.setdefault((exps, r.agent, r.kind, r.status), [0, 0, 0])
                g[0] += 1
                g[1] += episodes.get(r.key, 0)
                g[2] += files.get(r.key, 0)
    t = compact_table(title=f"would forget ({store.url})", show_lines=False)
    for c in ("experiments", "agent", "kind", "status", "runs", "episodes", "checkpoints"):
        t.add_column(c, justify="right" if c in ("runs", "episodes", "checkpoints") else "left")
    for (exps, agent, kind, status), (n, eps, cks) in sorted(groups.items()):
        t.add_row(exps, agent, kind, status, str(n), str(eps), str(cks))
    return t


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


RUN_KINDS = ("train", "eval")


def _check_kind(kind: str | None) -> None:
    if kind is not None and kind not in RUN_KINDS:
        raise TramError(f"unknown run kind {kind!r}", f"valid: {', '.join(RUN_KINDS)}")


@app.command()
@_machine_faults
def show(
    run: str = typer.Argument(..., help="Run key or a unique prefix of it"),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
) -> None:
    """Show one run: its config, provenance, outcomes and checkpoint."""
    from sqlalchemy import func, select

    from tram.store.models import Checkpoint, Episode, Metric, Run

    try:
        prefix = _key_prefix(run)
        store = _open_store(db, create=False)
        with store.session() as s:
            found = s.scalars(
                select(Run).where(Run.key.startswith(prefix, autoescape=True)).limit(2)
            ).all()
            if len(found) != 1:
                raise TramError(
                    f"{'no run' if not found else 'more than one run'} matches {run!r}",
                    "pass a longer key prefix; list keys with `tram runs`",
                )
            r = found[0]
            outcomes = dict(
                s.execute(
                    select(Episode.outcome, func.count())
                    .where(Episode.run_key == r.key)
                    .group_by(Episode.outcome)
                ).all()
            )
            n_metrics = s.scalar(select(func.count()).where(Metric.run_key == r.key))
            cks = s.scalars(select(Checkpoint).where(Checkpoint.run_key == r.key)).all()
    except TramError as exc:
        _fail(exc)
    console.print(f"[bold]run {r.key}[/] ({r.kind}, {r.status})")
    for k in (
        "agent",
        "agent_kind",
        "scenario",
        "seed",
        "thresholds",
        "depends_on",
        "code_version",
        "code_dirty",
        "host",
        "attempts",
        "started_at",
        "ended_at",
        "wall_time_s",
    ):
        console.print(f"  {k}: {getattr(r, k)}", highlight=False)
    console.print(f"  packages: {json.dumps(r.packages)}", highlight=False)
    if outcomes:
        n = sum(outcomes.values())
        console.print(
            "  outcomes: "
            + ", ".join(f"{o} {c} ({100 * c / n:.1f} %)" for o, c in sorted(outcomes.items()))
        )
    if n_metrics:
        console.print(f"  metrics: {n_metrics} points")
    for ck in cks:
        console.print(
            f"  checkpoint: {store.artifact_path(ck.path)} sha256 {ck.sha256[:16]} "
            f"({ck.bytes} bytes)",
            highlight=False,
        )
    if r.summary:
        console.print(f"  summary: {json.dumps(r.summary)}", highlight=False)
    console.print("  config:")
    console.print_json(json.dumps(r.config))
    if r.error:
        console.print("[red]error:[/]")
        console.print(r.error, highlight=False, markup=False)


db_app = typer.Typer(
    no_args_is_help=True, rich_markup_mode="markdown", help="The results database's schema."
)
app.add_typer(db_app, name="db")


@db_app.command("upgrade")
@_machine_faults
def db_upgrade(
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
    artifacts: Optional[Path] = typer.Option(None, "--artifacts", help=ARTIFACTS_HELP),
) -> None:
    """Migrate the database to this tram's schema, keeping every row (or create it).

    Every command also does this when it opens an older database."""
    from tram.store import schema
    from tram.store.db import default_url, shown_url, upgrade_database

    url = db or default_url()
    try:
        before, after = upgrade_database(url, artifacts)
    except TramError as exc:
        _fail(exc)
    url = shown_url(url)  # a server's password is never printed
    if before == after:
        console.print(
            f"{url}: schema version {schema.schema_version_of(after)}, up to date", highlight=False
        )
    else:
        was = "new" if before is None else f"version {schema.schema_version_of(before)}"
        console.print(
            f"{url}: upgraded from {was} to schema version {schema.schema_version_of(after)}",
            highlight=False,
        )


@db_app.command("artifacts")
@_machine_faults
def db_artifacts(
    path: Optional[Path] = typer.Argument(
        None, help="Folder that holds the checkpoints (absolute, or made absolute)"
    ),
    db: Optional[str] = typer.Option(None, "--db", help=DB_HELP),
) -> None:
    """Print the artifact root where the database's checkpoints are looked for, or record a
    new absolute one (after moving the checkpoints, or for a server database whose root was
    recorded relative)."""
    try:
        store = _open_store(db, create=False)
        if path is not None:
            if not path.is_dir():
                raise TramError(
                    f"{path} is not a folder", "pass the folder that holds the checkpoints"
                )
            store.set_artifact_root(path)
    except TramError as exc:
        _fail(exc)
    root = store.artifact_root
    state = "" if root.is_dir() else " (does not exist here)"
    console.print(
        f"{store.url}: artifact root {root}{state}; recorded {store.recorded_artifact_root!r}",
        highlight=False,
    )


@db_app.command("current")
@_machine_faults
def db_current(db: Optional[str] = typer.Option(None, "--db", help=DB_HELP)) -> None:
    """Print the database's schema version and this tram's, without changing anything."""
    from tram.store import schema
    from tram.store.db import default_url, read_revision, shown_url

    url = db or default_url()
    try:
        rev = read_revision(url)  # a missing file is an error, never created
    except TramError as exc:
        _fail(exc)
    url = shown_url(url)  # a server's password is never printed
    head = schema.schema_version_of(schema.head_revision())
    have = "none (empty)" if rev is None else schema.schema_version_of(rev)
    console.print(f"{url}: schema version {have}; this tram writes version {head}", highlight=False)


if __name__ == "__main__":  # pragma: no cover
    app()
