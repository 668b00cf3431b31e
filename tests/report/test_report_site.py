"""`tram report --all --out DIR`: every registered report in one static HTML page and its
Markdown twin, the figures as PNG files beside them, the runs' provenance, and what is missing
or failed listed; the page checked in a real headless browser (Debian's chromium).

The database comes from one in-process `tram sweep thesis` of tiny grids of three env kinds
(Paper D's intersection with scripted agents, Paper A's STG crossing with a scripted rule,
Paper E's Chain with its online learners); then the plan grows by a grid never swept, one of
whose runs is recorded as failed, and a report registered for the test raises.
"""

from __future__ import annotations

import html
import os
import re
import shutil
import socket
import subprocess
import tempfile
from html.parser import HTMLParser
from types import SimpleNamespace

import pytest
from cli_helpers import sweep_once, tram

from tram.report import registry

BASE_TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
train_env_steps = 300
train.model_fit = { env_steps = 200 }
train.mlemtrl = { log_every = 100, replan_every = 50 }
train.psrl = { log_every = 100, replan_every = 50 }

[scenarios.paperD-4cars]
env = "paperD"
params = { n_cars = 4 }
[scenarios.paperD-overtake]
env = "paperD"
params = { n_cars = 4, overtake = true }
trained_on = "paperD-4cars"
[scenarios.paperD-1car]
env = "paperD"
params = { n_cars = 1 }
[scenarios.paperD-2cars]
env = "paperD"
params = { n_cars = 2 }
[scenarios.paperA-single]
env = "stg"
params = { crossings = 1, invalid_action = "penalty" }
[scenarios.paperE-chain-s0]
env = "chain"
params = { slip = 0.01 }
[scenarios.paperE-chain-s1]
env = "chain"
params = { slip = 0.5 }
[scenarios.paperE-chain-realisable]
env = "chain"
params = { target = { setting = "realisable", sources = [{ slip = 0.01 }, { slip = 0.5 }] } }
train_from = { sources = [{ agent = "source-model", scenario = "paperE-chain-s0" }, { agent = "source-model", scenario = "paperE-chain-s1" }] }

# a scripted stand-in under Table 3's row label: the thesis's Oracle DQN row goes beside it
[agents.gap]
kind = "time_gap"
paper_label = "Oracle DQN"
[agents.go]
kind = "always_take_way"
# Fig. 5 plots the agent named dqn: a scripted stand-in
[agents.dqn]
kind = "always_yield"
[agents.keep-speed]
kind = "stg_keep_speed"
[agents.source-model]
kind = "model_fit"
[agents.mlemtrl]
kind = "mlemtrl"
paper_label = "MLEMTRL"
[agents.psrl]
kind = "psrl"
paper_label = "PSRL"

[experiments.paperD]
agents = ["gap", "go"]
scenarios = ["paperD-4cars", "paperD-overtake"]
seeds = [0, 1]
profile = "tiny"
[experiments.density]
agents = ["dqn"]
scenarios = ["paperD-1car", "paperD-2cars"]
seeds = [0]
profile = "tiny"
[experiments.paperA]
agents = ["keep-speed"]
scenarios = ["paperA-single"]
seeds = [0]
profile = "tiny"
[experiments.paperE]
agents = ["mlemtrl", "psrl"]
scenarios = ["paperE-chain-realisable"]
seeds = [0]
profile = "tiny"
[experiments.later]
agents = ["go"]
scenarios = ["paperD-2cars"]
seeds = [0, 1, 2]
profile = "tiny"
"""
THESIS = '[experiments.thesis]\ninclude = [{}]\nprofile = "tiny"\n'
SWEPT = ["paperA", "paperD", "density", "paperE"]
PROV = {"code_version": "c0ffee", "code_dirty": False, "packages": {}, "host": "h"}


def _boom(ctx):
    raise RuntimeError("boom")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    from tram.config import load_experiments
    from tram.runner.plan import plan
    from tram.store import open_store

    tmp = tmp_path_factory.mktemp("site")
    included = ", ".join(f'"{e}"' for e in SWEPT)
    exp, url, _ = sweep_once(tmp, BASE_TOML + THESIS.format(included), "thesis")
    # The plan grows by a grid never swept; one of its runs failed in another sweep.
    exp.write_text(BASE_TOML + THESIS.format(included + ', "later"'))
    later = plan(load_experiments(exp), "later")
    store = open_store(url)
    store.add_sweep("later", "tiny", "sha", "c0ffee", [j.row() for j in later[:1]])
    store.record_failure(later[0].key, "Traceback (most recent call last):\nValueError: bad", PROV)
    store.close()
    out = tmp / "report"
    registry.reports()  # the built-in reports first
    with pytest.MonkeyPatch.context() as mp:  # a report that raises: the others still show
        boom = registry.ReportSpec("D", "boom", "figure", "a figure that raises", "paperD", _boom)
        mp.setitem(registry.REPORTS, "figure:Dboom", boom)
        specs = registry.reports()
        r = tram("report", "--all", "--out", out, "-e", exp, "--db", url, columns=200)
    assert r.exit_code == 0, r.output
    return SimpleNamespace(
        tmp=tmp,
        exp=exp,
        url=url,
        out=out,
        output=r.output,
        specs=specs,
        later=later,
        html=(out / "index.html").read_text(),
        text=html.unescape((out / "index.html").read_text()),  # the page's text, unescaped
        md=(out / "report.md").read_text(),
    )


SHOWN_TABLES = {"A1", "D3", "D4", "E1", "E2"}
SHOWN_FIGURES = {"D5", "E2", "E4"}


def _section_md(md: str, spec) -> str:
    start = md.index(f"### {spec.id}: {spec.title}")
    end = md.find("\n## ", start)
    nxt = md.find("\n### ", start + 1)
    ends = [e for e in (end, nxt) if e != -1]
    return md[start : min(ends) if ends else len(md)]


def test_every_registered_report_has_its_section_in_both_pages(site):
    assert len(site.specs) > 20  # every paper's reports, and the test's own
    for spec in site.specs:
        assert f'<section id="{spec.kind}-{spec.id}"' in site.html, spec.id
        assert f"### {spec.id}: {spec.title}" in site.md, spec.id
    shown_tables = {
        s.id for s in site.specs if s.kind == "table" and "Not shown" not in _section_md(site.md, s)
    }
    shown_figures = {s.id for s in site.specs if s.kind == "figure" and "Not shown" not in _section_md(site.md, s)}  # fmt: skip
    assert shown_tables == SHOWN_TABLES and shown_figures == SHOWN_FIGURES
    assert f"wrote {site.out / 'index.html'}" in site.output.replace("\n", "")


def test_tables_are_the_format_md_tables_with_intervals_and_paper_rows(site):
    r = tram("report", "--table", "3", "-f", "md", "-e", site.exp, "--db", site.url)
    assert r.exit_code == 0, r.output
    table = [line for line in r.output.splitlines() if line.startswith("|")]
    assert len(table) >= 4
    d3 = _section_md(site.md, next(s for s in site.specs if s.id == "D3"))
    assert "\n".join(table) in d3  # the same cells, ours and the paper's
    assert "| *paper: Oracle DQN* |" in d3 and re.search(r"\d\.\d\d \[\d+\.\d, \d+\.\d\]", d3)
    # the HTML holds the same rows: the thesis's values in a row of class paper
    assert '<tr class="paper"><td>paper: Oracle DQN</td>' in site.html
    assert "paperA-single" in _section_md(site.md, next(s for s in site.specs if s.id == "A1"))


def test_figures_are_png_files_referenced_from_both_pages(site):
    for name in SHOWN_FIGURES:
        png = site.out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert (site.out / f"{name}.csv").stat().st_size > 0  # the numbers behind it
        assert f'<img src="{name}.png"' in site.html and f"]({name}.png)" in site.md


def test_missing_and_failed_runs_and_errors_are_listed(site):
    n = len(site.later)
    for page in (site.md, site.text):
        assert f"{n} of the plan's" in page and "(1 failed, " in page
        assert f"{n - 1} not swept" in page
        assert "tram sweep thesis --profile tiny" in page
        assert "ValueError: bad" in page and site.later[0].key[:12] in page
        assert "RuntimeError: boom" in page  # the raising report, with its reason
        assert "Dcal" in page and "run `tram sweep calibrate-paperD`" in page.replace(
            "<code>", "`"
        ).replace("</code>", "`")
    assert "| later | 3 | 0 | 0 | 0 | 1 | 2 |" in site.md
    assert "not shown (reasons in the report):" in site.output
    assert re.search(r"(table|figure)\s+Dboom", site.output)  # E2 the table, E2 the figure


def test_provenance_counts_the_runs_per_record(site, sql):
    done = sql(site.url, "select count(*) from runs where status = 'done'")[0][0]
    section = site.md[site.md.index("## Provenance") :]
    rows = [line.split(" | ") for line in section.splitlines() if re.match(r"\| \d+ \|", line)]
    assert rows and sum(int(r[0].strip("| ")) for r in rows) == done
    assert socket.gethostname() in section and "numpy" in section


def test_experiment_and_profile_options(site):
    out = site.tmp / "paperD-only"
    r = tram("report", "--all", "-x", "paperD", "--out", out, "-e", site.exp, "--db", site.url)
    assert r.exit_code == 0, r.output
    md = (out / "report.md").read_text()
    assert md.startswith("# tram report: experiment paperD, profile tiny")
    assert "all 8 runs of the plan are done." in md and "**Not shown:**" in md
    r = tram("report", "--all", "-p", "nope", "--out", out, "-e", site.exp, "--db", site.url)
    assert r.exit_code == 2 and "unknown profile 'nope'" in r.output


# --- in a real browser -------------------------------------------------------------------------


def _browser() -> str | None:
    return shutil.which("chromium") or (
        "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None
    )


class _Dom(HTMLParser):
    def __init__(self):
        super().__init__()
        self.body: dict[str, str] = {}
        self.imgs: list[str] = []
        self.tables = 0
        self.sections: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body":
            self.body = {k: v or "" for k, v in a.items()}
        elif tag == "img":
            self.imgs.append(a.get("src") or "")
        elif tag == "table" and a.get("class") == "report":
            self.tables += 1
        elif tag == "section":
            self.sections.append(a.get("id") or "")


def test_the_page_loads_in_a_headless_browser_with_every_table_and_image(site):
    browser = _browser()
    if browser is None:
        reason = "no chromium installed (apt-get install -y chromium)"
        if os.environ.get("TRAM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"TRAM_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    with tempfile.TemporaryDirectory() as profile:
        flags = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--window-size=1280,2000",
        ]
        url = (site.out / "index.html").resolve().as_uri()
        dump = subprocess.run(
            [browser, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120
        )
        shot = site.tmp / "screenshot.png"
        subprocess.run(
            [browser, *flags, f"--screenshot={shot}", url], capture_output=True, timeout=120
        )
    assert dump.returncode == 0, dump.stderr[-2000:]
    dom = _Dom()
    dom.feed(dump.stdout)
    # the page's load handler counted the images, and those that decoded to pixels
    assert dom.body.get("data-images") == str(len(SHOWN_FIGURES)), dom.body
    assert dom.body.get("data-images-ok") == str(len(SHOWN_FIGURES)), dom.body
    assert sorted(dom.imgs) == sorted(f"{n}.png" for n in SHOWN_FIGURES)
    assert dom.tables == len(SHOWN_TABLES)
    assert sorted(dom.sections) == sorted(f"{s.kind}-{s.id}" for s in site.specs)
    png = shot.read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(png[16:20], "big") == 1280
