"""`tram report --all --out DIR`: every registered table and figure in one static page.

`write_site` builds each report of the registry (every paper's tables, then its figures) from
the plan of one experiment under one profile (default `thesis`, which includes every paper's
grids), as `tram report --table N -x EXPERIMENT` would, and writes

- `DIR/index.html`: one self-contained HTML page (no network, no script needed to read it);
- `DIR/report.md`: its Markdown twin, the same sections and tables;
- `DIR/<id>.png` (and `<id>.csv`, the numbers behind it): every figure, referenced from both.

Tables come from the same table objects and cell formatting as `--format md`
(`tram.report.render`): every rate with its Wilson interval and spread over seeds, the
thesis's values in rows labelled `paper:`. What cannot be shown is listed, never hidden: a
report that raises (no runs yet, a scenario outside the plan, a bug) is a line with its error,
and the plan's runs that are not done are counted per experiment, with the command that would
run them. A last section gives the distinct provenance records (code version, dirty flag,
host, packages) of the runs the plan holds, with the runs counted per record.
"""

from __future__ import annotations

import html
import json
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import select

from tram.errors import TramError
from tram.report.registry import FigureReport, ReportContext, ReportSpec, reports
from tram.report.render import to_html, to_markdown
from tram.report.tables import FrameTable, OutcomeTable
from tram.store.models import Run

STATUSES = ("done", "pending", "running", "failed", "not swept")
#: failed runs listed by key, agent, scenario and last error line (the rest: counted)
MAX_FAILED_LISTED = 40


@dataclass
class RunCounts:
    """Statuses of a set of planned runs in the database ("not swept": no row yet)."""

    counts: Counter = field(default_factory=Counter)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    @property
    def missing(self) -> int:
        return self.total - self.counts["done"]

    def line(self) -> str:
        parts = [f"{self.counts[s]} {s}" for s in STATUSES if self.counts[s]]
        return f"{self.total} runs: " + (", ".join(parts) or "none")


@dataclass
class Section:
    """One report: what it showed, or why not."""

    spec: ReportSpec
    table: OutcomeTable | FrameTable | None = None
    figure: str | None = None  # file name in DIR
    numbers: str | None = None  # the figure's numbers, a CSV in DIR
    notes: list[str] = field(default_factory=list)
    error: str | None = None
    #: the runs of the plan of the experiment that defines the report, where the chosen
    #: experiment includes it (None: it is not part of the chosen plan)
    runs: RunCounts | None = None


@dataclass
class Site:
    experiment: str
    profile: str
    url: str
    out: Path
    sections: list[Section]
    runs: dict[str, RunCounts]  # per experiment of the plan (the chosen one and its includes)
    failed: list[tuple[str, str, str, int, str]]  # key, agent, scenario, seed, last error line
    provenance: list[dict[str, Any]]
    command: str  # what would run the plan's missing runs

    @property
    def index(self) -> Path:
        return self.out / "index.html"

    @property
    def markdown(self) -> Path:
        return self.out / "report.md"

    @property
    def not_shown(self) -> list[Section]:
        return [s for s in self.sections if s.error is not None]


def closure(file, name: str) -> list[str]:
    """`name` and every experiment it includes, directly or through others, in order."""
    out: list[str] = []

    def visit(n: str) -> None:
        if n not in out:
            out.append(n)
            for inc in file.experiment(n).include:
                visit(inc)

    visit(name)
    return out


def _safe_url(url: str) -> str:
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # not an SQLAlchemy URL: shown as given
        return url


def _error_line(exc: BaseException) -> str:
    if isinstance(exc, TramError):
        return exc.line()
    where = traceback.extract_tb(exc.__traceback__)[-1:]  # the line that raised
    at = f" (at {Path(where[0].filename).name}:{where[0].lineno})" if where else ""
    return f"{type(exc).__name__}: {exc}{at}"


def _counts(statuses: dict[str, str], keys: list[str]) -> RunCounts:
    return RunCounts(Counter(statuses.get(k, "not swept") for k in keys))


def _failed_runs(store, jobs, statuses) -> list[tuple[str, str, str, int, str]]:
    failed = [j for j in jobs if statuses.get(j.key) == "failed"]
    errors: dict[str, str] = {}
    with store.sessions() as s:
        for i in range(0, len(failed), 500):
            chunk = [j.key for j in failed[i : i + 500]]
            errors.update(s.execute(select(Run.key, Run.error).where(Run.key.in_(chunk))).all())
    out = []
    for j in failed:
        lines = (errors.get(j.key) or "").strip().splitlines()
        out.append((j.key, j.agent, j.scenario, j.seed, lines[-1] if lines else "(no error)"))
    return out


def provenance_records(store, keys: list[str]) -> list[dict[str, Any]]:
    """Distinct (code version, dirty, host, packages) of the finished runs among `keys`, most
    runs first, each with its count of runs."""
    found: Counter = Counter()
    with store.sessions() as s:
        for i in range(0, len(keys), 500):
            rows = s.execute(
                select(Run.code_version, Run.code_dirty, Run.host, Run.packages).where(
                    Run.key.in_(keys[i : i + 500]), Run.status == "done"
                )
            ).all()
            for code, dirty, host, packages in rows:
                pk = json.dumps(packages or {}, sort_keys=True)
                found[(code or "unknown", bool(dirty), host or "unknown", pk)] += 1
    return [
        {
            "code_version": code,
            "dirty": dirty,
            "host": host,
            "packages": json.loads(pk),
            "runs": n,
        }
        for (code, dirty, host, pk), n in sorted(found.items(), key=lambda kv: (-kv[1], kv[0]))
    ]


def _build(spec: ReportSpec, ctx: ReportContext, out: Path) -> Section:
    sec = Section(spec)
    try:
        result = spec.build(ctx)
        if spec.kind == "table":
            empty = result.frame.empty if isinstance(result, FrameTable) else not result.rows
            if empty:
                raise TramError(
                    f"no finished runs of experiment {ctx.experiment!r} (profile "
                    f"{ctx.profile}) for {spec.id}"
                )
            sec.table = result
            sec.notes = list(result.notes)
        else:
            path = Path(result.path)
            if not path.is_file():
                raise TramError(f"figure {spec.id}'s builder wrote no file at {path}")
            sec.figure = path.name if path.parent.resolve() == out.resolve() else None
            if sec.figure is None:  # a builder that ignored --output: copied in
                sec.figure = f"{spec.id}{path.suffix}"
                (out / sec.figure).write_bytes(path.read_bytes())
            if isinstance(result, FigureReport) and result.frame is not None:
                sec.numbers = f"{spec.id}.csv"
                result.frame.to_csv(out / sec.numbers, index=False)
    except Exception as exc:  # one report's error never stops the others
        sec.error = _error_line(exc)
    finally:
        import matplotlib.pyplot as plt

        plt.close("all")
    return sec


def write_site(
    store,
    file,
    experiment: str,
    profile: str | None,
    out: Path,
    progress: Callable[[str, int, int], None] | None = None,
) -> Site:
    """Build every registered report from `experiment`'s plan under `profile` (default: its
    own) into `out`; `progress(report id, index, total)` is called before each report."""
    from tram.runner.plan import plan

    prof = file.profile(profile or file.experiment(experiment).profile).name
    # the chosen experiment's plan first, then each experiment it includes (a part of it)
    plans = {name: plan(file, name, prof) for name in closure(file, experiment)}
    jobs = plans[experiment]
    out.mkdir(parents=True, exist_ok=True)
    statuses = store.statuses(j.key for j in jobs)
    runs = {name: _counts(statuses, [j.key for j in p]) for name, p in plans.items()}
    specs = reports()
    sections = []
    for i, spec in enumerate(specs):
        if progress is not None:
            progress(spec.id, i, len(specs))
        figure = out / f"{spec.id}.png" if spec.kind == "figure" else None
        # Its own experiment's plan where the chosen one includes it (the same runs, and no
        # other paper's); else the chosen plan, as `tram report ... -x EXPERIMENT` builds it.
        name = spec.experiment if spec.experiment in plans else experiment
        ctx = ReportContext(
            store=store,
            experiments=file,
            experiment=name,
            profile=prof,
            jobs=plans[name],
            output=figure,
        )
        for old in (figure, out / f"{spec.id}.csv") if figure is not None else ():
            old.unlink(missing_ok=True)  # never show an older report's figure as this one's
        sec = _build(spec, ctx, out)
        if spec.experiment in plans:
            sec.runs = runs[spec.experiment]
        sections.append(sec)
    if progress is not None:
        progress("provenance", len(specs), len(specs))
    command = f"tram sweep {experiment} --profile {prof}"
    site = Site(
        experiment=experiment,
        profile=prof,
        url=_safe_url(store.url),
        out=out,
        sections=sections,
        runs=runs,
        failed=_failed_runs(store, jobs, statuses),
        provenance=provenance_records(store, [j.key for j in jobs]),
        command=command,
    )
    site.markdown.write_text(to_site_markdown(site))
    site.index.write_text(to_site_html(site))
    return site


# --- what both pages say ---------------------------------------------------------------------


def _papers(site: Site) -> dict[str, list[Section]]:
    out: dict[str, list[Section]] = {}
    for sec in site.sections:
        out.setdefault(sec.spec.paper, []).append(sec)
    return out


def _fix(site: Site, sec: Section) -> str:
    """The command that would produce what a section lacks."""
    if sec.runs is None:
        return (
            f"experiment {site.experiment} does not include {sec.spec.experiment}, which "
            f"defines {sec.spec.id}: run `tram sweep {sec.spec.experiment}`, then "
            f"`tram report --{sec.spec.kind} {sec.spec.id}`"
        )
    if sec.runs.missing == 0:
        return ""
    retry = " --retry-failed" if sec.runs.counts["failed"] else ""
    return f"run `{site.command}{retry}`"


def _runs_line(site: Site, sec: Section) -> str:
    if sec.runs is None:
        return (
            f"built from experiment {site.experiment}'s plan (profile {site.profile}); "
            f"{sec.spec.experiment}, which defines {sec.spec.id}, is not part of it"
        )
    return f"from experiment {sec.spec.experiment}'s plan (profile {site.profile}): " + (
        sec.runs.line()
    )


def _total(site: Site) -> RunCounts:
    return site.runs[site.experiment]


def _package_text(packages: dict[str, str]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(packages.items())) or "—"


def _summary_rows(site: Site) -> list[list[str]]:
    rows = []
    for name, rc in site.runs.items():
        if name == site.experiment and len(site.runs) > 1:
            continue  # the whole plan: its row comes last
        rows.append([name, str(rc.total), *(str(rc.counts[s]) for s in STATUSES)])
    if len(site.runs) > 1:
        rc = _total(site)
        rows.append(
            [f"{site.experiment} (each run once)", str(rc.total)]
            + [str(rc.counts[s]) for s in STATUSES]
        )
    return rows


def _heading(site: Site) -> str:
    return f"tram report: experiment {site.experiment}, profile {site.profile}"


def _missing_line(site: Site) -> str:
    rc = _total(site)
    if rc.missing == 0:
        return f"all {rc.total} runs of the plan are done."
    retry = " (`--retry-failed` reruns the failed)" if rc.counts["failed"] else ""
    return (
        f"{rc.missing} of the plan's {rc.total} runs are not done ({rc.counts['failed']} failed, "
        f"{rc.counts['not swept']} not swept, {rc.counts['pending']} pending, "
        f"{rc.counts['running']} running): `{site.command}` runs them{retry}."
    )


# --- Markdown --------------------------------------------------------------------------------


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def to_site_markdown(site: Site) -> str:
    shown = len(site.sections) - len(site.not_shown)
    out = [
        f"# {_heading(site)}",
        "",
        f"Database `{site.url}`; {shown} of {len(site.sections)} registered reports shown. "
        "Rates: ours pooled over seeds [Wilson 95 % interval] ±sd over seeds; rows "
        "labelled `paper:` are the thesis's values. Figures: PNG files beside this file, "
        "their numbers in the CSV of the same name.",
        "",
        "## Runs",
        "",
        _missing_line(site),
        "",
        "| experiment | planned | " + " | ".join(STATUSES) + " |",
        "|---|" + "---|" * (len(STATUSES) + 1),
        *("| " + " | ".join(r) + " |" for r in _summary_rows(site)),
        "",
    ]
    if site.not_shown:
        out += ["## Not shown", ""]
        for sec in site.not_shown:
            fix = _fix(site, sec)
            out.append(
                f"- **{sec.spec.id}** ({sec.spec.kind}): {sec.error}" + (f"; {fix}" if fix else "")
            )
        out.append("")
    if site.failed:
        out += [f"## Failed runs ({len(site.failed)})", ""]
        out += ["| run | agent | scenario | seed | error |", "|---|---|---|---|---|"]
        for key, agent, scen, seed, err in site.failed[:MAX_FAILED_LISTED]:
            out.append(f"| `{key[:12]}` | {agent} | {scen} | {seed} | {_md_cell(err)} |")
        if len(site.failed) > MAX_FAILED_LISTED:
            out.append(
                f"\n{len(site.failed) - MAX_FAILED_LISTED} more: `tram runs --status failed`"
            )
        out.append("")
    for paper, secs in _papers(site).items():
        out += [f"## Paper {paper}", ""]
        for sec in secs:
            out += [f"### {sec.spec.id}: {sec.spec.title}", "", f"_{_runs_line(site, sec)}_", ""]
            if sec.error is not None:
                fix = _fix(site, sec)
                out += [f"**Not shown:** {sec.error}" + (f"; {fix}" if fix else ""), ""]
                continue
            if sec.table is not None:
                out.append(to_markdown(sec.table))
            if sec.figure is not None:
                out.append(f"![{sec.spec.id}: {sec.spec.title}]({sec.figure})")
                out.append("")
                if sec.numbers:
                    out += [f"numbers: [{sec.numbers}]({sec.numbers})", ""]
            out += [f"_{n}_" for n in sec.notes]
            if sec.notes:
                out.append("")
    out += [
        "## Provenance",
        "",
        "Distinct provenance records of the plan's finished runs "
        "(`tram show KEY` gives one run's).",
        "",
        "| runs | code version | dirty | host | packages |",
        "|---|---|---|---|---|",
    ]
    for p in site.provenance:
        out.append(
            f"| {p['runs']} | `{p['code_version'][:12]}` | {'yes' if p['dirty'] else 'no'} | "
            f"{_md_cell(p['host'])} | {_md_cell(_package_text(p['packages']))} |"
        )
    if not site.provenance:
        out.append("| 0 | — | — | — | — |")
    return "\n".join(out) + "\n"


# --- HTML ------------------------------------------------------------------------------------

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 78em; color: #222; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table.report, table.plain { border-collapse: collapse; margin: 0.5em 0; font-size: 0.85em; }
table.report caption { text-align: left; font-weight: bold; padding: 0.3em 0; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.5em; vertical-align: top; }
th { background: #f4f4f4; } td.num { text-align: right; white-space: nowrap; }
tr.paper td { font-style: italic; color: #555; background: #fafaf0; }
.legend, .runs, .note { font-size: 0.85em; color: #555; }
.missing { color: #a00; } code { background: #f4f4f4; padding: 0 0.2em; }
section { overflow-x: auto; } figure { margin: 0.5em 0; }
figure img { max-width: 100%; box-sizing: border-box; border: 1px solid #eee; }
td.packages { font-size: 0.85em; max-width: 50em; }
"""

#: Marks the page once its images have loaded: data-images="N" and data-images-ok="M" (the
#: ones with pixels) on <body>, so a headless browser's DOM dump tells whether each loaded.
SCRIPT = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; });
  document.body.setAttribute("data-images", String(imgs.length));
  document.body.setAttribute("data-images-ok", String(ok.length));
});
"""


def _code(text: str) -> str:
    """Markdown's `code` spans as <code>, the rest escaped."""
    parts = text.split("`")
    return "".join(
        f"<code>{html.escape(p, quote=False)}</code>" if i % 2 else html.escape(p, quote=False)
        for i, p in enumerate(parts)
    )


def _anchor(sec: Section) -> str:
    """table-E2, figure-E2: a paper may number a table and a figure alike."""
    return html.escape(f"{sec.spec.kind}-{sec.spec.id}")


def _plain_table(cols: list[str], rows: list[list[str]], classes: dict[int, str] | None = None):
    """A table of cells already escaped; `classes`: column index -> its cells' class."""
    classes = classes or {}
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="{classes[i]}">{c}</td>' if i in classes else f"<td>{c}</td>"
            for i, c in enumerate(r)
        )
        + "</tr>"
        for r in rows
    )
    return f'<table class="plain"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def to_site_html(site: Site) -> str:
    esc = html.escape
    shown = len(site.sections) - len(site.not_shown)
    body = [
        f"<h1>{esc(_heading(site))}</h1>",
        f"<p>Database <code>{esc(site.url)}</code>; {shown} of {len(site.sections)} "
        "registered reports shown. Rates: ours pooled over seeds [Wilson 95 % interval] ±sd "
        "over seeds; rows labelled <em>paper:</em> are the thesis's values. "
        '<a href="report.md">Markdown version</a>.</p>',
        '<nav><ul class="toc">',
    ]
    for paper, secs in _papers(site).items():
        links = ", ".join(
            f'<a href="#{_anchor(s)}"'
            + (' class="missing"' if s.error else "")
            + f">{esc(s.spec.id)}</a>"
            for s in secs
        )
        body.append(f"<li>Paper {esc(paper)}: {links}</li>")
    body += ["</ul></nav>", '<h2 id="runs">Runs</h2>', f"<p>{_code(_missing_line(site))}</p>"]
    numbers = {i: "num" for i in range(1, len(STATUSES) + 2)}
    rows = [[esc(c) for c in r] for r in _summary_rows(site)]
    body.append(_plain_table(["experiment", "planned", *STATUSES], rows, numbers))
    if site.not_shown:
        body.append('<h2 id="not-shown">Not shown</h2><ul class="missing">')
        for sec in site.not_shown:
            fix = _fix(site, sec)
            body.append(
                f'<li><a href="#{_anchor(sec)}">{esc(sec.spec.id)}</a> '
                f"({sec.spec.kind}): {_code(sec.error or '')}"
                + (f"; {_code(fix)}" if fix else "")
                + "</li>"
            )
        body.append("</ul>")
    if site.failed:
        body.append(f'<h2 id="failed">Failed runs ({len(site.failed)})</h2>')
        rows = [
            [f"<code>{esc(k[:12])}</code>", esc(a), esc(sc), str(sd), esc(err)]
            for k, a, sc, sd, err in site.failed[:MAX_FAILED_LISTED]
        ]
        body.append(_plain_table(["run", "agent", "scenario", "seed", "error"], rows))
        if len(site.failed) > MAX_FAILED_LISTED:
            more = len(site.failed) - MAX_FAILED_LISTED
            body.append(f"<p>{more} more: <code>tram runs --status failed</code></p>")
    for paper, secs in _papers(site).items():
        body.append(f"<h2>Paper {esc(paper)}</h2>")
        for sec in secs:
            kind = "table" if sec.spec.kind == "table" else "figure"
            body.append(
                f'<section id="{_anchor(sec)}" class="{kind}">'
                f"<h3>{esc(sec.spec.id)}: {esc(sec.spec.title)}</h3>"
                f'<p class="runs">{esc(_runs_line(site, sec))}</p>'
            )
            if sec.error is not None:
                fix = _fix(site, sec)
                body.append(
                    f'<p class="missing">Not shown: {_code(sec.error)}'
                    + (f"; {_code(fix)}" if fix else "")
                    + "</p></section>"
                )
                continue
            if sec.table is not None:
                body.append(to_html(sec.table))
            if sec.figure is not None:
                numbers = f' <a href="{esc(sec.numbers)}">numbers (CSV)</a>' if sec.numbers else ""
                body.append(
                    f'<figure><img src="{esc(sec.figure)}" alt="{esc(sec.spec.id)}: '
                    f'{esc(sec.spec.title)}"><figcaption>{esc(sec.spec.title)}.{numbers}'
                    "</figcaption></figure>"
                )
            body += [f'<p class="note">{esc(n)}</p>' for n in sec.notes]
            body.append("</section>")
    body += [
        '<h2 id="provenance">Provenance</h2>',
        "<p>Distinct provenance records of the plan's finished runs "
        "(<code>tram show KEY</code> gives one run's).</p>",
    ]
    rows = [
        [
            str(p["runs"]),
            f"<code>{esc(p['code_version'][:12])}</code>",
            "yes" if p["dirty"] else "no",
            esc(p["host"]),
            esc(_package_text(p["packages"])),
        ]
        for p in site.provenance
    ] or [["0", "—", "—", "—", "—"]]
    cols = ["runs", "code version", "dirty", "host", "packages"]
    body.append(_plain_table(cols, rows, {0: "num", 4: "packages"}))
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(_heading(site))}</title><style>{STYLE}</style>"
        f"<script>{SCRIPT}</script></head>\n<body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
