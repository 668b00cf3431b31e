"""Render outcome tables to the terminal (rich), Markdown, LaTeX, CSV and HTML.

Every renderer also takes a `FrameTable` (a table of any other numbers, e.g. mean return with
its spread over seeds): its frame's columns as they are, the paper's rows after ours labelled
as the paper's, as in outcome tables.
"""

from __future__ import annotations

import html
import io
import math
import numbers

import pandas as pd
from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

from tram.report.labels import threshold_label
from tram.report.tables import FrameTable, OutcomeTable, Row

HEAD = {
    "goal": "Goal reached %",
    "safe_stop": "Safe stop %",
    "collision": "Collision %",
    "deadlock": "Deadlock %",
    "timeout": "Timeout %",
}


def _fmt(x: float | None, digits: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _rate_cell(r) -> str:
    s = f"{r.value:.2f} [{r.lo:.1f}, {r.hi:.1f}]"
    return s + ("" if math.isnan(r.seed_sd) else f" ±{r.seed_sd:.1f}")


def _thr(row: Row, empty: str = "—") -> str:
    return threshold_label(row.thresholds, row.resolved, empty=empty)


def display_rows(table: OutcomeTable) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """Header and (style, cells) rows: ours, then the paper's row labelled as such."""
    cols = [
        "Agent",
        "Profile",
        "Thresholds",
        "Seeds",
        "Episodes",
        *(_head(o) for o in _outcomes(table)),
        "Success time s",
    ]
    if table.spec.training_time:
        cols.append("Training time h")
    rows: list[tuple[str, list[str]]] = []
    for r in table.rows:
        st = _fmt(r.success_time) + (
            "" if math.isnan(r.success_time_sd) else f" ±{r.success_time_sd:.2f}"
        )
        cells = [
            r.agent,
            r.profile,
            _thr(r),
            str(r.seeds),
            str(r.episodes),
            *(_rate_cell(r.rates[o]) for o in _outcomes(table)),
            st,
        ]
        if table.spec.training_time:
            cells.append(_fmt(r.training_time_h, 3))
        rows.append(("ours", cells))
        if r.paper:
            p = r.paper
            pc = [
                f"paper: {r.paper_label}",
                "thesis",
                "",
                "",
                "2000",
                *(_fmt(p.get(o)) for o in _outcomes(table)),
                _fmt(p.get("success_time")),
            ]
            if table.spec.training_time:
                pc.append(_fmt(p.get("training_time_h"), 0))
            rows.append(("paper", pc))
    return cols, rows


LEGEND = (
    "rates: ours pooled over seeds [Wilson 95 % interval] ±sd over seeds; "
    "'paper:' rows are the thesis's values"
)


SHORT = {
    "Goal reached %": "Goal %",
    "Safe stop %": "Safe stop %",
    "Collision %": "Collision %",
    "Deadlock %": "Deadlock %",
    "Timeout %": "Timeout %",
    "Success time s": "Success s",
    "Training time h": "Train h",
}


def compact_table(**kw) -> Table:
    """The terminal tables' style: no frame, two spaces between columns, a blank line between
    rows, so the thesis tables' columns fit 80 columns whole."""
    kw.setdefault("show_lines", True)
    return Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, collapse_padding=True, **kw)


def to_text(renderable, width: int) -> str:
    """What a terminal `width` columns wide shows, as plain text (no ANSI codes)."""
    out = Console(
        file=io.StringIO(),
        width=width,
        color_system=None,
        force_terminal=False,
        highlight=False,
        legacy_windows=False,
    )
    out.print(renderable)
    return "\n".join(line.rstrip() for line in out.file.getvalue().splitlines()) + "\n"


def _outcomes(table: OutcomeTable) -> tuple[str, ...]:
    """The columns: the env kind's outcome labels in its order (`OutcomeTable.outcomes`); a
    table built by hand without them shows its rows' outcomes."""
    if table.outcomes:
        return tuple(table.outcomes)
    return tuple(dict.fromkeys(o for r in table.rows for o in r.rates))


def _head(o: str) -> str:
    return HEAD.get(o) or o.replace("_", " ").capitalize() + " %"


def _terminal_outcomes(table: OutcomeTable) -> tuple[str, ...]:
    """The outcomes the thesis's own table reports (Tables 3-4: no timeout column); every
    outcome for a table without paper values."""
    reported = {k for v in table.spec.paper.values() for k in v}
    return tuple(o for o in _outcomes(table) if o in reported) or _outcomes(table)


def _short_thr(row: Row) -> str:
    # "zeta=0.9" rather than "zeta_threshold=0.9": the name alone would not fit 80 columns.
    return threshold_label(row.thresholds, row.resolved, short=True)


def to_rich(table: OutcomeTable, wide: bool = False) -> Table:
    """The terminal table. By default the thesis table's columns, each rate over three lines
    (value, Wilson interval, sd over seeds), with profile, thresholds, episodes and seeds under
    the agent's name: 80 columns hold it. `wide` shows every outcome and field a column each."""
    if isinstance(table, FrameTable):
        return _frame_rich(table)
    if wide:
        return _to_rich_wide(table)
    shown = _terminal_outcomes(table)
    hidden = [_head(o) for o in _outcomes(table) if o not in shown]
    more = f"; --wide adds {', '.join(hidden)}" if hidden else ""
    notes = "".join(f"\n{n}" for n in getattr(table, "notes", ()))
    t = compact_table(
        title=f"{table.spec.title} — scenario {table.scenario}",
        caption="rates: ours pooled over seeds, Wilson 95 % interval below, "
        f"±sd over seeds; 'paper:' rows are the thesis's values{more}" + notes,
    )
    t.add_column("Agent")
    for o in shown:  # unit on its own line: headers no wider than the intervals under them
        t.add_column(SHORT.get(_head(o), _head(o)).replace(" %", "\n%"), justify="right")
    t.add_column("Success\ns", justify="right")
    if table.spec.training_time:
        t.add_column("Train\nh", justify="right")
    for r in table.rows:
        first = [
            r.agent,
            f"({r.profile})",
            _short_thr(r),
            f"n={r.episodes}, {r.seeds} seed{'' if r.seeds == 1 else 's'}",
        ]
        cells = ["\n".join(x for x in first if x)]
        for o in shown:
            q = r.rates[o]
            sd = "" if math.isnan(q.seed_sd) else f"\n±{q.seed_sd:.1f}"
            cells.append(f"{q.value:.2f}\n{q.lo:.1f}–{q.hi:.1f}{sd}")
        cells.append(
            _fmt(r.success_time)
            + ("" if math.isnan(r.success_time_sd) else f"\n±{r.success_time_sd:.2f}")
        )
        if table.spec.training_time:
            cells.append(_fmt(r.training_time_h, 3))
        t.add_row(*(Text(c) for c in cells))  # Text: brackets are not markup
        if r.paper:
            p = r.paper
            pc = [
                f"paper:\n{r.paper_label}\n(thesis)",
                *(_fmt(p.get(o)) for o in shown),
                _fmt(p.get("success_time")),
            ]
            if table.spec.training_time:
                pc.append(_fmt(p.get("training_time_h"), 0))
            t.add_row(*(Text(c) for c in pc), style="dim italic")
    return t


def _to_rich_wide(table: OutcomeTable) -> Table:
    """Every column of the Markdown table; interval on a second line, profile under the agent."""
    cols, rows = display_rows(table)
    show_thr = any(r.thresholds for r in table.rows)
    t = compact_table(title=f"{table.spec.title} — scenario {table.scenario}", caption=LEGEND)
    t.add_column("Agent (profile)")
    if show_thr:
        t.add_column("Thresholds")
    t.add_column("Episodes (seeds)", justify="right")
    for c in cols[5:]:
        t.add_column(SHORT.get(c, c), justify="right")
    for style, cells in rows:
        agent, prof, thr, seeds, eps, *rest = cells
        rest = [c.replace(" [", "\n[", 1) if "[" in c else c for c in rest]
        first = [f"{agent}\n({prof})" if prof else agent]
        if show_thr:
            first.append(thr)
        first.append(f"{eps} ({seeds})" if seeds else eps)
        t.add_row(
            *(Text(c) for c in (*first, *rest)), style="dim italic" if style == "paper" else None
        )
    return t


def to_markdown(table: OutcomeTable | FrameTable) -> str:
    if isinstance(table, FrameTable):
        return _frame_markdown(table)
    cols, rows = display_rows(table)
    out = [
        f"**{table.spec.title}** (scenario `{table.scenario}`)",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    for style, cells in rows:
        cells = [f"*{c}*" if style == "paper" and c else c for c in cells]
        out.append("| " + " | ".join(cells) + " |")
    out += ["", f"_{LEGEND}_"]
    return "\n".join(out) + "\n"


def _tex(s: str) -> str:
    for a, b in (
        ("\\", r"\textbackslash{}"),
        ("%", r"\%"),
        ("_", r"\_"),
        ("&", r"\&"),
        ("#", r"\#"),
        ("±", r"$\pm$"),
        ("—", "--"),
    ):
        s = s.replace(a, b)
    return s


def to_latex(table: OutcomeTable | FrameTable) -> str:
    if isinstance(table, FrameTable):
        return _frame_latex(table)
    cols, rows = display_rows(table)
    lines = [
        r"\begin{table}",
        r"\centering",
        r"\small",
        r"\caption{" + _tex(f"{table.spec.title} ({table.scenario}). {LEGEND}.") + "}",
        r"\begin{tabular}{" + "l" * 3 + "r" * (len(cols) - 3) + "}",
        r"\toprule",
        " & ".join(_tex(c) for c in cols) + r" \\",
        r"\midrule",
    ]
    for style, cells in rows:
        cells = [_tex(c) for c in cells]
        if style == "paper":
            cells = [r"\textit{" + c + "}" if c else c for c in cells]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def to_frame(table: OutcomeTable | FrameTable) -> pd.DataFrame:
    """Tidy numbers for machines: one line per row, ours and the paper's."""
    if isinstance(table, FrameTable):
        return _frame_frame(table)
    recs = []
    for r in table.rows:
        rec = {
            "source": "ours",
            "agent": r.agent,
            "profile": r.profile,
            "thresholds": threshold_label(r.thresholds, r.resolved, ascii=True),  # "": none
            "scenario": table.scenario,
            "seeds": r.seeds,
            "episodes": r.episodes,
        }
        for o in _outcomes(table):
            q = r.rates[o]
            rec.update(
                {
                    f"{o}_pct": q.value,
                    f"{o}_wilson_lo": q.lo,
                    f"{o}_wilson_hi": q.hi,
                    f"{o}_seed_sd": q.seed_sd,
                }
            )
        rec.update(
            {
                "success_time_s": r.success_time,
                "success_time_seed_sd": r.success_time_sd,
                "training_time_h": r.training_time_h,
                "code_versions": " ".join(r.code_versions),
                "run_keys": " ".join(k[:12] for k in r.run_keys),
            }
        )
        for name, v in sorted(r.values.items()):  # extra per-episode values (Row.values)
            rec.update({f"{name}_mean": v.mean, f"{name}_seed_sd": v.seed_sd, f"{name}_n": v.n})
            if v.share is not None:
                rec.update(
                    {
                        f"{name}_share_pct": v.share.value,
                        f"{name}_share_wilson_lo": v.share.lo,
                        f"{name}_share_wilson_hi": v.share.hi,
                    }
                )
        recs.append(rec)
        if r.paper:
            p = {
                "source": "paper",
                "agent": r.paper_label,
                "scenario": table.scenario,
                "episodes": 2000,
                "success_time_s": r.paper.get("success_time"),
                "training_time_h": r.paper.get("training_time_h"),
            }
            p.update({f"{o}_pct": r.paper.get(o) for o in _outcomes(table)})
            recs.append(p)
    df = pd.DataFrame.from_records(recs)
    for col in ("seeds", "episodes"):  # counts stay integers where the paper's rows have none
        if col in df:
            df[col] = df[col].astype("Int64")
    return df


def to_csv(table: OutcomeTable | FrameTable) -> str:
    buf = io.StringIO()
    to_frame(table).to_csv(buf, index=False)
    return buf.getvalue()


# --- FrameTable: any frame, the paper's rows labelled as such -------------------------------

PAPER_ROWS = "'paper:' rows are the thesis's values"


def _frame_columns(table: FrameTable) -> list[str]:
    """Our columns in the frame's order, then any only the paper's frame has."""
    cols = [str(c) for c in table.frame.columns]
    if table.paper is not None:
        cols += [str(c) for c in table.paper.columns if str(c) not in cols]
    return cols


def _frame_records(table: FrameTable) -> list[tuple[str, dict]]:
    """(source, record) rows: ours in order, each of the paper's after our last row with the
    same first column (and the paper's rows before it), else at the end."""
    out = [("ours", {str(k): v for k, v in r.items()}) for r in table.frame.to_dict("records")]
    if table.paper is None:
        return out
    cols = _frame_columns(table)
    first = cols[0] if cols else None
    for rec in table.paper.to_dict("records"):
        rec = {str(k): v for k, v in rec.items()}
        same = [i for i, (_, r) in enumerate(out) if first in r and r[first] == rec.get(first)]
        out.insert(same[-1] + 1 if same else len(out), ("paper", rec))
    return out


def _is_missing(v) -> bool:
    try:
        return v is None or bool(pd.isna(v))
    except (TypeError, ValueError):  # a list or array: a value
        return False


def _value(v) -> str:
    """A cell: numbers to 4 significant digits (whole digits of large ones), NaN as —."""
    if _is_missing(v):
        return "—"
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return str(v)
    if isinstance(v, numbers.Integral):
        return str(int(v))
    text = f"{v:.4g}"
    return f"{v:.0f}" if "e" in text and abs(v) >= 1 else text


def _frame_cells(table: FrameTable) -> tuple[list[str], list[tuple[str, list[str]]]]:
    cols = _frame_columns(table)
    rows = []
    for source, rec in _frame_records(table):
        cells = [_value(rec.get(c)) for c in cols]
        if source == "paper" and cells:
            cells[0] = "paper: " + ("" if _is_missing(rec.get(cols[0])) else cells[0])
        rows.append((source, cells))
    return cols, rows


def _numeric(table: FrameTable, col: str) -> bool:
    frames = [f for f in (table.frame, table.paper) if f is not None and col in f.columns]
    return bool(frames) and all(pd.api.types.is_numeric_dtype(f[col]) for f in frames)


def _frame_legend(table: FrameTable) -> str:
    return PAPER_ROWS if table.paper is not None and not table.paper.empty else ""


def _frame_rich(table: FrameTable) -> Table:
    cols, rows = _frame_cells(table)
    legend = _frame_legend(table)
    t = compact_table(  # Text: brackets in a title are not markup
        title=Text(table.title), caption=Text(legend) if legend else None, show_lines=False
    )
    for c in cols:
        t.add_column(c, justify="right" if _numeric(table, c) else "left", overflow="fold")
    for source, cells in rows:
        t.add_row(*(Text(c) for c in cells), style="dim italic" if source == "paper" else None)
    return t


def _md(cell: str) -> str:
    return cell.replace("|", "\\|")  # a bar would end the cell


def _frame_markdown(table: FrameTable) -> str:
    cols, rows = _frame_cells(table)
    out = [
        f"**{table.title}**",
        "",
        "| " + " | ".join(map(_md, cols)) + " |",
        "|" + "---|" * len(cols),
    ]
    for source, cells in rows:
        cells = [f"*{_md(c)}*" if source == "paper" and c else _md(c) for c in cells]
        out.append("| " + " | ".join(cells) + " |")
    if _frame_legend(table):
        out += ["", f"_{_frame_legend(table)}_"]
    return "\n".join(out) + "\n"


def _frame_latex(table: FrameTable) -> str:
    cols, rows = _frame_cells(table)
    legend = _frame_legend(table)
    caption = table.title + (f". {legend}." if legend else "")
    lines = [
        r"\begin{table}",
        r"\centering",
        r"\small",
        r"\caption{" + _tex(caption) + "}",
        r"\begin{tabular}{" + "".join("r" if _numeric(table, c) else "l" for c in cols) + "}",
        r"\toprule",
        " & ".join(_tex(c) for c in cols) + r" \\",
        r"\midrule",
    ]
    for source, cells in rows:
        cells = [_tex(c) for c in cells]
        if source == "paper":
            cells = [r"\textit{" + c + "}" if c else c for c in cells]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def _frame_frame(table: FrameTable) -> pd.DataFrame:
    """`source` (ours | paper), then every column; the numbers as they are."""
    cols = _frame_columns(table)
    recs = [{"source": source, **rec} for source, rec in _frame_records(table)]
    df = pd.DataFrame.from_records(recs, columns=["source", *cols])
    for c in cols:  # whole-number columns stay whole where the paper's rows have none
        frames = [f for f in (table.frame, table.paper) if f is not None and c in f.columns]
        if any(pd.api.types.is_integer_dtype(f[c]) for f in frames):
            try:
                df[c] = df[c].astype("Int64")
            except (TypeError, ValueError):  # the other frame's values are not whole
                pass
    return df


# --- HTML: the same cells as Markdown, for `tram report --all` ------------------------------


def _html_table(caption: str, cols: list[str], rows, right: set[int], legend: str) -> str:
    esc = html.escape
    out = [f'<table class="report"><caption>{esc(caption)}</caption>', "<thead><tr>"]
    out += [f"<th>{esc(c)}</th>" for c in cols]
    out.append("</tr></thead><tbody>")
    for source, cells in rows:
        tds = "".join(
            f'<td class="num">{esc(c)}</td>' if i in right else f"<td>{esc(c)}</td>"
            for i, c in enumerate(cells)
        )
        out.append(f'<tr class="{"paper" if source == "paper" else "ours"}">{tds}</tr>')
    out.append("</tbody></table>")
    if legend:
        out.append(f'<p class="legend">{esc(legend)}</p>')
    return "".join(out) + "\n"


def to_html(table: OutcomeTable | FrameTable) -> str:
    """An HTML table of the Markdown table's cells (`display_rows`, or a FrameTable's own
    columns): the paper's rows after ours, class `paper`; numeric columns class `num`."""
    if isinstance(table, FrameTable):
        cols, rows = _frame_cells(table)
        right = {i for i, c in enumerate(cols) if _numeric(table, c)}
        return _html_table(table.title, cols, rows, right, _frame_legend(table))
    cols, rows = display_rows(table)
    caption = f"{table.spec.title} (scenario {table.scenario})"
    return _html_table(caption, cols, rows, set(range(3, len(cols))), LEGEND)
