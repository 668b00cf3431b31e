"""The table of `tram eval`: outcomes at evaluation-time env overrides (Paper C Fig. 7).

One row per scenario × agent × thresholds × override values (e.g. `ood_speed`), built with the
outcome-table code of `tram.report.tables` from the runs of one `EvalPlan`: every outcome label
of the env kind, pooled over seeds with its Wilson 95 % interval and the sd over seeds; and for
every extra per-episode value the runs report: for a count or flag (whole numbers in every
episode, e.g. Paper C's `fallback_steps`) the share of episodes where it is > 0 (Fig. 7's
"criterion violated at least once": a_safe used) with its Wilson interval; for a continuous
value (e.g. a mean c_v) its mean with the sd over seeds. The CSV has both for every value.
The thesis gives Fig. 7 as a plot only, so there are no paper values to print beside ours.
The caption under the table is the env kind's (`EnvKind.eval_caption`: what its overrides
reproduce), or `GENERIC_CAPTION` for a kind that names none.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field

import pandas as pd

from tram.contract.envs import env_kinds
from tram.report.labels import threshold_label
from tram.report.render import _tex, compact_table
from tram.report.stats import mean_and_spread, seed_spread, wilson_interval
from tram.report.tables import (
    Rate,
    TableSpec,
    _episode_values,
    build_outcome_table,
    resolved_thresholds,
)

#: The caption under the table of an env kind with no `eval_caption` of its own.
GENERIC_CAPTION = "outcomes at evaluation-time overrides; no paper values beside them"


@dataclass
class ValueStat:
    """One extra per-episode value over a row's episodes."""

    mean: float
    mean_sd: float  # sd over runs (seeds) of the per-run mean
    #: percent of episodes where the value is > 0, Wilson interval, sd over seeds
    positive: Rate
    whole: bool  # whole numbers in every episode: a count or a flag


@dataclass
class EvalRow:
    scenario: str
    agent: str
    overrides: dict[str, float]
    thresholds: dict[str, float]
    seeds: int
    episodes: int
    rates: dict[str, Rate]
    values: dict[str, ValueStat]
    run_keys: list[str]
    #: thresholds resolved when the runs ran (c_v_safe = "auto"): name -> one value per run
    resolved: dict[str, list[float]] = field(default_factory=dict)
    #: AUROC of the per-decision c_v, this override against in distribution (mean, sd over
    #: seeds, seeds), where the runs and their in-distribution references stored the scores
    auroc: tuple[float, float, int] | None = None


@dataclass
class EvalTable:
    experiment: str
    profile: str
    override_names: tuple[str, ...]
    units: dict[str, str] = field(default_factory=dict)  # override name -> unit
    outcomes: tuple[str, ...] = ()  # the env kind's labels, in its order
    value_names: tuple[str, ...] = ()
    #: value names shown as a share of episodes > 0 (counts, flags); the rest as a mean
    share_values: frozenset[str] = frozenset()
    rows: list[EvalRow] = field(default_factory=list)
    unknown: dict[str, int] = field(default_factory=dict)  # labels the env kind does not know
    #: the env kind's `eval_caption` (one per kind, where several), else GENERIC_CAPTION
    caption: str = GENERIC_CAPTION

    @property
    def title(self) -> str:
        over = (
            ", ".join(
                n + (f" ({self.units[n]})" if self.units.get(n) else "")
                for n in self.override_names
            )
            or "no override"
        )
        return f"Evaluation at {over} — experiment {self.experiment} (profile {self.profile})"

    @property
    def notes(self) -> list[str]:
        return [
            *(
                f"unknown outcome {k!r}: {n} episodes (in the totals, in no column)"
                for k, n in sorted(self.unknown.items())
            ),
            self.caption,
        ]


def build_eval_table(store, plan) -> EvalTable:
    """Rows of the finished runs of `plan` (a `tram.runner.evaluate_plan.EvalPlan`)."""
    table = EvalTable(plan.experiment, plan.profile, plan.override_names, dict(plan.units))
    groups: dict[tuple[str, str], list[str]] = {}
    env_of: dict[str, str] = {}
    for j in plan.jobs:
        over = json.dumps(j.config.get("eval_overrides", {}), sort_keys=True)
        groups.setdefault((j.scenario, over), []).append(j.key)
        env_of[j.scenario] = j.config["env"]["kind"]
    kinds = {env_of[s] for s, _ in groups}
    if len(kinds) == 1:  # one env kind: its labels make the columns
        table.outcomes = env_kinds()[next(iter(kinds))].outcomes.labels
    else:  # several: every label, in first-seen order
        table.outcomes = tuple(
            dict.fromkeys(lab for k in sorted(kinds) for lab in env_kinds()[k].outcomes.labels)
        )
    if kinds:
        table.caption = "; ".join(
            dict.fromkeys(env_kinds()[k].eval_caption or GENERIC_CAPTION for k in sorted(kinds))
        )
    names: dict[str, None] = {}
    configs = {j.key: j.config for j in plan.jobs}
    for (scenario, over), keys in groups.items():
        spec = TableSpec("eval", table.title, scenario, paper={}, training_time=False)
        part = build_outcome_table(
            store,
            spec,
            scenario=scenario,
            profile=plan.profile,
            run_keys=keys,
            outcomes=env_kinds()[env_of[scenario]].outcomes,
            experiment=plan.experiment,
        )
        for label, n in part.unknown.items():
            table.unknown[label] = table.unknown.get(label, 0) + n
        values = _episode_values(store, sorted({k for r in part.rows for k in r.run_keys}))
        for r in part.rows:
            mine = values[values["key"].isin(r.run_keys)]
            stats = _value_stats(mine)
            names.update(dict.fromkeys(stats))
            nan = Rate(math.nan, math.nan, math.nan, math.nan, r.episodes)
            table.rows.append(
                _with_run_data(
                    EvalRow(
                        scenario=scenario,
                        agent=r.agent,
                        overrides=json.loads(over),
                        thresholds=r.thresholds,
                        seeds=r.seeds,
                        episodes=r.episodes,
                        rates={o: r.rates.get(o, nan) for o in table.outcomes},
                        values=stats,
                        run_keys=r.run_keys,
                    ),
                    store,
                    configs,
                )
            )
    table.value_names = tuple(sorted(names))
    table.share_values = frozenset(
        v for v in names if all(r.values[v].whole for r in table.rows if v in r.values)
    )
    table.rows.sort(
        key=lambda r: (
            r.scenario,
            r.agent,
            sorted(r.thresholds.items()),
            sorted(r.overrides.items()),
        )
    )
    return table


def _with_run_data(row: EvalRow, store, configs: dict[str, dict]) -> EvalRow:
    """The row's resolved thresholds (from its runs' summaries) and its c_v AUROC."""
    from tram.report import auroc as A

    seed = {k: (configs.get(k) or {}).get("seed", 0) for k in row.run_keys}
    row.resolved = resolved_thresholds(store, seed)  # per run, by seed
    if row.overrides:
        got = A.run_aurocs(store, {k: configs[k] for k in row.run_keys if k in configs})
        if got:
            mean, sd = mean_and_spread([a for a, _, _ in got.values()])
            row.auroc = (mean, sd, len(got))
    return row


def _value_stats(frame: pd.DataFrame) -> dict[str, ValueStat]:
    """Per value: mean (sd over runs), and the share of episodes where it is > 0 with its
    Wilson interval (sd over runs); NaN (an episode that reported none) is left out."""
    if frame.empty:
        return {}
    frame = frame.assign(value=pd.to_numeric(frame["value"], errors="coerce")).dropna()
    out = {}
    for name, g in frame.groupby("name"):
        v = g["value"].to_numpy(float)
        per_run = g.groupby("key")["value"]
        k, n = int((v > 0).sum()), len(v)
        lo, hi = wilson_interval(k, n)
        share_sd = 100 * seed_spread(per_run.apply(lambda x: float((x > 0).mean())).tolist())
        out[str(name)] = ValueStat(
            float(v.mean()),
            seed_spread(per_run.mean().tolist()),
            Rate(100 * k / n, 100 * lo, 100 * hi, share_sd, n),
            whole=bool((v == v.round()).all()),
        )
    return out


# --- rendering ------------------------------------------------------------------------------


def _over(r: EvalRow) -> str:
    return ", ".join(f"{v:g}" for _, v in sorted(r.overrides.items())) or "—"


def _thr(r: EvalRow, short: bool = False, empty: str = "—") -> str:
    return threshold_label(r.thresholds, r.resolved, short=short, empty=empty)


def _head(label: str) -> str:
    return label.replace("_", " ").capitalize()


def _cell(q: Rate, sep: str = "\n") -> str:
    if math.isnan(q.value):
        return "—"
    sd = "" if math.isnan(q.seed_sd) else f"{sep}±{q.seed_sd:.1f}"
    return f"{q.value:.2f}{sep}{q.lo:.1f}–{q.hi:.1f}{sd}"


def to_rich(table: EvalTable, wide: bool = False):
    """The terminal table: each rate over three lines (value, Wilson interval, sd over
    seeds); thresholds and episodes under the agent's name. By default the outcomes and the
    counts' shares > 0 (Fig. 7's quantities), so 80 columns hold it; `wide` adds the means of
    continuous values."""
    from rich.text import Text

    multi = len({r.scenario for r in table.rows}) > 1
    shown = [v for v in table.value_names if wide or v in table.share_values]
    hidden = [v for v in table.value_names if v not in shown]
    legend = "rates: % pooled over seeds, Wilson 95 % interval below, ±sd over seeds"
    if table.share_values:
        legend += "; '>0 %': share of episodes where the value is > 0"
    if set(shown) - table.share_values:
        legend += "; 'mean': over episodes, ±sd over seeds"
    if hidden:
        legend += f"; --wide adds the mean of {', '.join(hidden)}"
    # One space between columns and intervals never wrapped: Paper C's five rates and the
    # AUROC fit 80 columns whole; the agent's cell (thresholds) wraps, never ellipsized.
    t = compact_table(title=table.title, caption="\n".join([legend, *table.notes]), padding=(0, 0))
    t.add_column("Agent", overflow="fold")
    t.add_column(
        "\n".join(n.replace("_", "\n") for n in table.override_names) or "override", justify="right"
    )
    for o in table.outcomes:
        t.add_column(f"{_head(o)}\n%", justify="right", no_wrap=True)
    for v in shown:
        unit = ">0 %" if v in table.share_values else "mean"
        t.add_column(f"{v.replace('_', chr(10))}\n{unit}", justify="right", no_wrap=True)
    with_auroc = any(r.auroc for r in table.rows)
    if with_auroc:
        t.add_column("c_v\nAUROC", justify="right", no_wrap=True)
    for r in table.rows:
        seeds = f"{r.seeds} seed" + "s" * (r.seeds != 1)
        first = [
            r.agent,
            f"[{r.scenario}]" if multi else "",
            _thr(r, short=True) if r.thresholds else "",
            f"n={r.episodes}, {seeds}",
        ]
        cells = [
            "\n".join(x for x in first if x),
            _over(r),
            *(_cell(r.rates[o]) for o in table.outcomes),
            *(_value_cell(table, r, v) for v in shown),
            *([_auroc_cell(r)] if with_auroc else []),
        ]
        t.add_row(*(Text(c) for c in cells))  # Text: brackets are not markup
    return t


def _auroc_cell(r: EvalRow, sep: str = "\n") -> str:
    if r.auroc is None:
        return "—"
    mean, sd, _ = r.auroc
    return f"{mean:.3f}" + ("" if math.isnan(sd) else f"{sep}±{sd:.3f}")


def _value_cell(table: EvalTable, r: EvalRow, v: str, sep: str = "\n") -> str:
    if v not in r.values:
        return "—"
    if v in table.share_values:
        return _cell(r.values[v].positive, sep)
    x = r.values[v]
    return f"{x.mean:.3g}" + ("" if math.isnan(x.mean_sd) else f"{sep}±{x.mean_sd:.2g}")


def _columns(table: EvalTable) -> list[str]:
    return [
        "Scenario",
        "Agent",
        "Thresholds",
        *table.override_names,
        "Seeds",
        "Episodes",
        *(f"{_head(o)} %" for o in table.outcomes),
        *(f"{v} >0 %" for v in table.value_names if v in table.share_values),
        *(f"{v} mean" for v in table.value_names),
        *(["c_v AUROC"] if any(r.auroc for r in table.rows) else []),
    ]


def _cells(table: EvalTable, r: EvalRow) -> list[str]:
    def wide(q: Rate) -> str:
        if math.isnan(q.value):
            return "—"
        sd = "" if math.isnan(q.seed_sd) else f" ±{q.seed_sd:.1f}"
        return f"{q.value:.2f} [{q.lo:.1f}, {q.hi:.1f}]{sd}"

    return [
        r.scenario,
        r.agent,
        _thr(r),
        *(f"{r.overrides.get(n, math.nan):g}" for n in table.override_names),
        str(r.seeds),
        str(r.episodes),
        *(wide(r.rates[o]) for o in table.outcomes),
        *(
            wide(r.values[v].positive) if v in r.values else "—"
            for v in table.value_names
            if v in table.share_values
        ),
        *(
            f"{r.values[v].mean:.3g}"
            + ("" if math.isnan(r.values[v].mean_sd) else f" ±{r.values[v].mean_sd:.2g}")
            if v in r.values
            else "—"
            for v in table.value_names
        ),
        *([_auroc_cell(r, " ")] if any(x.auroc for x in table.rows) else []),
    ]


LEGEND = (
    "rates: % pooled over seeds [Wilson 95 % interval] ±sd over seeds; '>0 %': share of "
    "episodes where the value is > 0; 'mean': over episodes ±sd over seeds; 'c_v AUROC' "
    "(without the criterion): the chosen action's c_v at every decision as a detector of "
    "this override against the in-distribution run of the same checkpoint, mean ±sd over seeds"
)


def to_markdown(table: EvalTable) -> str:
    cols = _columns(table)
    out = [f"**{table.title}**", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(_cells(table, r)) + " |" for r in table.rows]
    out += ["", f"_{LEGEND}_", *(f"\n_{n}_" for n in table.notes)]
    return "\n".join(out) + "\n"


def to_latex(table: EvalTable) -> str:
    cols = _columns(table)
    lines = [
        r"\begin{table}",
        r"\centering",
        r"\small",
        r"\caption{" + _tex(f"{table.title}. {LEGEND}. {table.caption}.") + "}",
        r"\begin{tabular}{" + "l" * 3 + "r" * (len(cols) - 3) + "}",
        r"\toprule",
        " & ".join(_tex(c) for c in cols) + r" \\",
        r"\midrule",
    ]
    lines += [" & ".join(_tex(c) for c in _cells(table, r)) + r" \\" for r in table.rows]
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def to_frame(table: EvalTable) -> pd.DataFrame:
    """Tidy numbers: one line per row, every rate with its interval and sd over seeds."""
    recs = []
    for r in table.rows:
        rec = {
            "scenario": r.scenario,
            "agent": r.agent,
            "thresholds": threshold_label(r.thresholds, r.resolved, ascii=True),  # "": none
            **{n: r.overrides.get(n) for n in table.override_names},
            "seeds": r.seeds,
            "episodes": r.episodes,
        }
        named = [(f"{o}", r.rates[o]) for o in table.outcomes]
        named += [
            (f"{v}_positive", r.values[v].positive) for v in table.value_names if v in r.values
        ]
        for name, q in named:
            rec.update(
                {
                    f"{name}_pct": q.value,
                    f"{name}_wilson_lo": q.lo,
                    f"{name}_wilson_hi": q.hi,
                    f"{name}_seed_sd": q.seed_sd,
                }
            )
        for v in (v for v in table.value_names if v in r.values):
            rec.update({f"{v}_mean": r.values[v].mean, f"{v}_mean_seed_sd": r.values[v].mean_sd})
        for name, got in r.resolved.items():
            rec[f"{name}_resolved_mean"] = sum(got) / len(got)
            rec[f"{name}_resolved"] = " ".join(f"{x:.4g}" for x in got)
        if r.auroc is not None:
            rec.update({"cv_auroc": r.auroc[0], "cv_auroc_seed_sd": r.auroc[1]})
        rec["run_keys"] = " ".join(k[:12] for k in r.run_keys)
        recs.append(rec)
    return pd.DataFrame.from_records(recs)


def to_csv(table: EvalTable) -> str:
    buf = io.StringIO()
    to_frame(table).to_csv(buf, index=False)
    return buf.getvalue()
