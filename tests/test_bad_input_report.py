"""`tram report` given a report, agent or output its experiment cannot serve: one line naming
the problem and a fix that can help (exit 2), never a "bug in tram" or a hint at another
experiment than the one passed with -x."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from tests.conftest import ROOT
from tram.cli import app
from tram.store import open_store


@pytest.fixture
def db(tmp_path):
    url = f"sqlite:///{tmp_path / 'tram.db'}"
    open_store(url).close()  # a tram database with no runs
    return url


def _report(db, *args):
    out = CliRunner().invoke(
        app, ["report", *map(str, args), "--db", db, "-e", str(ROOT / "experiments.toml")]
    )
    return out.exit_code, " ".join(out.output.split())  # one line, however the terminal wraps


@pytest.mark.parametrize(
    ("table", "scenario", "fix"),
    [("4", "paperD-overtake", "pass --experiment paperD"), ("C1", "paperC", "--experiment paperC")],
)
def test_a_table_of_a_scenario_the_experiment_lacks_names_it(db, table, scenario, fix):
    code, line = _report(db, "--table", table, "-x", "smoke")
    assert code == 2
    assert line.startswith(
        f"error: experiment 'smoke' has no scenario '{scenario}' (its scenarios: paperD-4cars)"
    )
    assert fix in line and "tram sweep smoke" not in line


def test_a_figure_to_an_unsupported_suffix_lists_png_and_pdf(db, tmp_path):
    code, line = _report(db, "--figure", "8", "-o", tmp_path / "f.txt")
    assert code == 2
    assert line == (
        f"error: --output {tmp_path / 'f.txt'}: a figure is written as .png or .pdf "
        "(end the path in .png or .pdf; the numbers go to a .csv beside it)"
    )
    code, line = _report(db, "--curves", "abc", "-o", tmp_path / "c.txt")
    assert code == 2 and "a figure is written as .png or .pdf" in line


def test_an_agent_the_experiment_lacks_is_named_with_its_agents(db):
    code, line = _report(db, "--figure", "6", "-x", "smoke", "--agent", "nosuch")
    assert code == 2
    assert line.startswith("error: experiment 'smoke' has no agent 'nosuch' (pass --agent one of ")
    assert "qmdp-ie" in line and "paperD" not in line


def test_figure_6_hints_at_the_experiment_passed(db):
    code, line = _report(db, "--figure", "6", "-x", "smoke", "--agent", "qmdp-ie")
    assert code == 2
    assert "run `tram sweep smoke` first" in line and "tram sweep paperD" not in line


def test_curves_take_the_advertised_form(db):
    code, line = _report(db, "--list")
    assert code == 0 and "--curves A --curves B" in line and "RUN..." not in line
    code, line = _report(db, "--curves", "a", "--curves", "b")
    assert code == 2 and "no run matches 'a'" in line  # parsed as two runs, none known
