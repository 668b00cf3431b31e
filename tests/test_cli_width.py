"""The CLI at 80 columns: `tram runs` and `tram report --table` show keys, agent names and
intervals whole; `--wide`, `--status` choices, `-f terminal -o FILE`, `forget --experiment`;
report failures end in one error line, never a traceback."""

import functools
import math
import re

import cli_helpers
import pytest
from typer.testing import CliRunner

from tram.cli import app
from tram.report.render import to_rich, to_text
from tram.report.stats import wilson_interval
from tram.report.tables import OutcomeTable, Rate, Row, TableSpec

# Long names on purpose: the longest agent and scenario names experiments.toml has.
TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
[scenarios.paperD-4cars]
env = "paperD"
params = { n_cars = 2 }
[agents.always-take-way]
kind = "always_take_way"
[agents.always-yield]
kind = "always_yield"
[agents.time-gap]
kind = "time_gap"
paper_label = "Oracle DQN"
[experiments.paperD]  # the experiment that defines Paper D's tables
agents = ["always-take-way", "always-yield", "time-gap"]
scenarios = ["paperD-4cars"]
seeds = [0, 1]
profile = "tiny"
[experiments.other]
agents = ["always-yield"]
scenarios = ["paperD-4cars"]
seeds = [7]
profile = "tiny"
[experiments.density]  # defines Fig. 5; never swept here
agents = ["always-yield"]
scenarios = ["paperD-4cars"]
seeds = [0]
profile = "tiny"
"""
AGENTS = ("always-take-way", "always-yield", "time-gap")
runner = CliRunner()


tram = functools.partial(cli_helpers.tram, columns=80)  # a narrow terminal unless a test says


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    exp, url, _ = cli_helpers.sweep_once(tmp_path_factory.mktemp("width"), TOML, "paperD", 80)
    return exp, url


def assert_fits(text: str, width: int = 80) -> None:
    assert "…" not in text, text
    assert max(len(line) for line in text.splitlines()) <= width, text


def test_runs_at_80_columns_shows_keys_agents_scenarios_whole(swept, sql):
    _, url = swept
    r = tram("runs", "--db", url)
    assert r.exit_code == 0, r.output
    assert_fits(r.output)
    keys = [k for (k,) in sql(url, "select key from runs")]
    assert len(keys) == 6
    for k in keys:
        assert k[:8] in r.output
    for name in (*AGENTS, "paperD-4cars"):
        assert name in r.output
    # A key as shown is a prefix `tram show` accepts.
    shown = next(w for w in r.output.split() if keys[0].startswith(w) and len(w) == 8)
    assert tram("show", shown, "--db", url).exit_code == 0


def test_runs_wide_adds_columns(swept):
    _, url = swept
    narrow, wide = tram("runs", "--db", url), tram("runs", "--db", url, "--wide", columns=200)
    for col in ("episodes", "wall s", "ended"):
        assert col not in narrow.output and col in wide.output
    assert "…" not in wide.output


def test_status_is_one_of_four_choices(swept):
    _, url = swept
    r = tram("runs", "--db", url, "--status", "finished")
    assert r.exit_code == 2 and "pending" in r.output and "failed" in r.output
    assert tram("runs", "--db", url, "--status", "done").output.count("paperD-4cars") == 6
    assert "paperD-4cars" not in tram("runs", "--db", url, "--status", "failed").output
    r = tram("forget", "--db", url, "--status", "finished")
    assert r.exit_code == 2


def test_report_table_at_80_columns_shows_every_interval_whole(swept, sql):
    exp, url = swept
    r = tram("report", "--table", "3", "-e", exp, "--db", url, "--scenario", "paperD-4cars")
    assert r.exit_code == 0, r.output
    assert_fits(r.output)
    for agent in AGENTS:
        assert agent in r.output
    assert "Oracle DQN" in r.output  # the paper's row, from time-gap's paper_label
    counts = {
        (a, o): n
        for a, o, n in sql(
            url,
            "select r.agent, e.outcome, count(*) from runs r "
            "join episodes e on e.run_key = r.key "
            "group by r.agent, e.outcome",
        )
    }
    for agent in AGENTS:
        n = sum(v for (a, _), v in counts.items() if a == agent)
        for outcome in ("goal", "safe_stop", "collision", "deadlock"):
            lo, hi = wilson_interval(counts.get((agent, outcome), 0), n)
            assert f"{100 * lo:.1f}–{100 * hi:.1f}" in r.output, (agent, outcome)
    assert "Timeout" not in r.output.split("──")[0]  # not a column of the thesis's Table 3
    wide = tram("report", "--table", "3", "-e", exp, "--db", url, "--wide", columns=250)
    assert "Timeout %" in wide.output and "Episodes (seeds)" in wide.output
    assert_fits(wide.output, 250)


def test_terminal_format_to_a_file_writes_what_the_terminal_shows(swept, tmp_path):
    exp, url = swept
    shown = tram("report", "--table", "3", "-e", exp, "--db", url).output
    out = tmp_path / "t3.txt"
    r = tram("report", "--table", "3", "-e", exp, "--db", url, "-f", "terminal", "-o", out)
    assert r.exit_code == 0 and f"wrote {out}" in r.output
    text = out.read_text()
    assert "\x1b" not in text and "|---" not in text  # plain text, not Markdown
    assert text.splitlines() == [line.rstrip() for line in shown.splitlines()]


def test_belief_report_refuses_markdown(swept):
    _, url = swept
    r = tram("report", "--belief", "-f", "md", "--db", url)
    assert r.exit_code == 2 and "-f terminal or -f csv" in r.output


def test_forget_by_experiment(tmp_path, sql):
    exp = tmp_path / "experiments.toml"
    exp.write_text(TOML)
    url = f"sqlite:///{tmp_path / 'tram.db'}"
    for name in ("paperD", "other"):
        assert tram("sweep", name, "-e", exp, "--db", url, "--workers", "0").exit_code == 0
    assert "no run matches" in tram("forget", "--experiment", "nope", "--db", url).output
    r = tram("forget", "--experiment", "other", "--db", url, "--yes")
    assert r.exit_code == 0 and "forgot 1 run and" in r.output
    assert sql(url, "select count(*) from runs where seed = 7") == [(0,)]
    assert sql(url, "select count(*) from runs")[0][0] == 6


def test_report_failure_is_one_line_exit_2(swept, monkeypatch):
    exp, url = swept
    from tram.report import render
    from tram.report.paper_d import figures

    def broken(*a, **k):
        raise ValueError("'yerr' must not contain negative values\nsecond line")

    monkeypatch.setattr(render, "to_rich", broken)
    monkeypatch.setattr(figures, "density_frame", broken)
    for args in (["--table", "3"], ["--figure", "5"]):
        r = tram("report", *args, "-e", exp, "--db", url)
        assert r.exit_code == 2, r.output
        assert "Traceback" not in r.output and "second line" not in r.output
        (line,) = [ln for ln in r.output.splitlines() if ln.strip()]
        assert line.startswith("error: cannot build the report: ValueError: 'yerr'")
    monkeypatch.setenv("TRAM_TRACEBACK", "1")  # developers can still see the traceback
    with pytest.raises(ValueError):
        runner.invoke(
            app, ["report", "--figure", "5", "-e", str(exp), "--db", url], catch_exceptions=False
        )


def _rate(k: int, n: int, sd: float) -> Rate:
    lo, hi = wilson_interval(k, n)
    return Rate(100 * k / n, 100 * lo, 100 * hi, sd, n)


def test_to_rich_at_80_columns_keeps_thresholds_intervals_and_paper_rows():
    """The renderer alone, with thresholds and a training-time column (Table 3's widest)."""
    n = 2000
    counts = {"goal": 1999, "safe_stop": 1, "collision": 0, "deadlock": 0, "timeout": 0}
    row = Row(
        agent="always-take-way",
        profile="paper",
        thresholds={"zeta_threshold": 0.95},
        seeds=5,
        episodes=n,
        rates={o: _rate(k, n, 0.1) for o, k in counts.items()},
        success_time=15.49,
        success_time_sd=math.nan,
        training_time_h=123.456,
        run_keys=[],
        code_versions=[],
        paper_label="QMDP-IE",
        paper={
            "goal": 80.0,
            "safe_stop": 18.15,
            "collision": 1.35,
            "deadlock": 0.5,
            "success_time": 17.14,
            "training_time_h": None,
        },
    )
    spec = TableSpec(
        "3",
        "Paper D Table 3: result summary for the 4-car scenario",
        "paperD-4cars",
        {"QMDP-IE": row.paper},
        training_time=True,
    )
    table = OutcomeTable(spec=spec, scenario="paperD-4cars", rows=[row])
    text = to_text(to_rich(table), 80)
    assert_fits(text)
    for s in (
        "always-take-way",
        "zeta=0.95",
        "n=2000, 5 seeds",
        "paper:",
        "QMDP-IE",
        "99.95",
        "99.7–100.0",
        "0.0–0.2",
        "123.456",
    ):
        assert s in text, s


@pytest.mark.parametrize("group", [(), ("db",)])
def test_command_lists_show_whole_one_line_summaries(group):
    """`tram --help` lists each command by its docstring's first paragraph: one sentence,
    never a paragraph cut mid-sentence by the docstring's own line breaks."""
    out = tram(*group, "--help").output
    panel = out[out.index("Commands") :]
    entries, current = [], None
    for line in panel.splitlines()[1:]:
        body = line.strip("│ ╰─╯")
        if not body:
            continue
        name, _, text = line.strip("│").partition("  ")
        if name.strip():
            current = [text.strip()]
            entries.append(current)
        elif current is not None:
            current.append(body.strip())
    assert len(entries) >= 2
    for parts in entries:
        summary = " ".join(parts)
        assert summary.endswith((".", ")")), summary
        assert not re.search(r"\. [A-Z]", summary), summary  # no second sentence run on


def _commands(group=None, path=()):
    """Every command path of the CLI, groups included (`()` is `tram` itself)."""
    import typer.main

    group = group or typer.main.get_command(app)
    yield path
    for name, cmd in getattr(group, "commands", {}).items():
        yield from _commands(cmd, (*path, name))


def _help_paragraphs(text: str) -> list[list[str]]:
    """The description's paragraphs (between the usage line and the first panel), as lines."""
    body = text[text.index("Usage:") :].split("╭")[0].splitlines()[1:]
    paragraphs, cur = [], []
    for line in body:
        if line.strip():
            cur.append(line.strip())
        elif cur:
            paragraphs.append(cur)
            cur = []
    return paragraphs + ([cur] if cur else [])


@pytest.mark.parametrize("columns", [80, 120])
def test_every_help_text_reflows_its_paragraphs(columns):
    """A paragraph's line ends only where the next word would not fit: never at the
    docstring's own line breaks (`--table 3 is Paper D's` / `Table 3`)."""
    paths = list(_commands())
    assert {("report",), ("eval",), ("runs",), ("db", "upgrade")} <= set(paths)
    for path in paths:
        out = tram(*path, "--help", columns=columns).output
        assert max(map(len, out.splitlines())) <= columns, (path, out)
        paragraphs = _help_paragraphs(out)
        assert paragraphs, (path, out)
        for lines in paragraphs:
            for line, nxt in zip(lines, lines[1:]):
                # 1 space of margin each side; the next word would have overflowed the line
                assert len(line) + 1 + len(nxt.split()[0]) > columns - 2, (path, line, nxt)


def test_help_reflow_catches_a_docstring_break():
    """The check above fails on rich markup mode, which keeps a paragraph's line breaks."""
    from tram import cli

    old = cli.app.rich_markup_mode
    cli.app.rich_markup_mode = "rich"
    try:
        out = tram("report", "--help").output
    finally:
        cli.app.rich_markup_mode = old
    lines = next(p for p in _help_paragraphs(out) if any("Table 3" in x for x in p))
    assert any(len(a) + 1 + len(b.split()[0]) <= 78 for a, b in zip(lines, lines[1:])), lines


@pytest.mark.parametrize("command", ["runs", "forget"])
def test_status_choices_are_shown_whole(command):
    out = tram(command, "--help").output
    words = re.findall(r"[a-z]+", out)
    for status in ("pending", "running", "done", "failed"):
        assert status in words, (status, out)
    assert "faile" not in words


def test_runs_wide_at_80_columns_truncates_nothing(swept, sql):
    _, url = swept
    r = tram("runs", "--db", url, "--wide")
    assert r.exit_code == 0 and "…" not in r.output, r.output
    words = r.output.split()
    for w in ("eval", "done", "episodes", "ended"):
        assert w in words, w
    for key, seed in sql(url, "select key, seed from runs"):
        line = next(ln for ln in r.output.splitlines() if ln.startswith(key[:12]))
        assert f" {seed} " in line  # the seed column, whole


def test_report_csv_counts_are_integers_and_empty_cells_empty(swept):
    exp, url = swept
    r = tram("report", "--table", "3", "-e", exp, "--db", url, "-f", "csv")
    assert r.exit_code == 0, r.output
    import csv
    import io

    recs = list(csv.DictReader(io.StringIO(r.stdout)))
    assert {x["source"] for x in recs} == {"ours", "paper"}  # the paper's rows have no seeds
    assert r.stdout.isascii(), r.stdout
    for x in recs:
        assert re.fullmatch(r"\d*", x["seeds"]) and re.fullmatch(r"\d+", x["episodes"]), x
        assert x["thresholds"] == ""  # no threshold axis in this experiment: empty, not "—"
    assert {x["seeds"] for x in recs if x["source"] == "ours"} == {"2"}


def test_version_names_the_package_and_the_code_version():
    import tram as pkg
    from tram.runner.provenance import code_version

    r = tram("--version")
    assert r.exit_code == 0
    assert r.output.startswith(f"tram {pkg.__version__} (code version {code_version()[0][:12]}")


@pytest.mark.parametrize("seeds, words", [(1, "n=40, 1 seed"), (3, "n=40, 3 seeds")])
def test_a_row_counts_its_seeds_in_the_singular_and_the_plural(seeds, words):
    n = 40
    row = Row(
        agent="always-yield",
        profile="smoke",
        thresholds={},
        seeds=seeds,
        episodes=n,
        rates={o: _rate(0, n, 0.0) for o in ("goal", "safe_stop", "collision", "deadlock")},
        success_time=math.nan,
        success_time_sd=math.nan,
        training_time_h=None,
        run_keys=[],
        code_versions=[],
    )
    spec = TableSpec("3", "Paper D Table 3", "paperD-4cars", {}, training_time=False)
    text = to_text(to_rich(OutcomeTable(spec=spec, scenario="paperD-4cars", rows=[row])), 80)
    assert words in text and "1 seeds" not in text
