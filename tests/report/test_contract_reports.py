"""Reports of what the plug-in contract declares: tables of any frame (`FrameTable`), learning
curves in the run's own metric unit, and `tram eval`'s caption from the env kind."""

from __future__ import annotations

import csv
import dataclasses
import io

import matplotlib.figure
import pandas as pd
import pytest
from cli_helpers import tram
from test_tables import PLAN_TOML, record_plan, write_experiments

from tram.contract import envs
from tram.report import registry
from tram.report.render import to_csv
from tram.report.tables import FrameTable
from tram.store import open_store
from tram.store.models import Metric

PROV = {"code_version": "c0ffee", "code_dirty": False, "packages": {}, "host": "h"}


# --- a --table builder that returns any frame ---------------------------------------------


def _regret_table(ctx) -> FrameTable:
    keys = ctx.eval_keys("paperD-4cars")
    frame = pd.DataFrame(
        {
            "agent": ["oracle", "ucb"],
            "seeds": [len(keys), 3],
            "regret_mean": [12.5, 40.25],
            "regret_seed_sd": [1.5, float("nan")],
        }
    )
    paper = pd.DataFrame({"agent": ["oracle"], "regret_mean": [11.0]})
    return FrameTable(
        "Paper Z Table 9: regret after 100 episodes",
        frame,
        notes=("regret: cumulative over episodes",),
        paper=paper,
    )


@pytest.fixture
def frame_report(db_url, tmp_path, monkeypatch):
    exp = write_experiments(tmp_path, PLAN_TOML)
    record_plan(db_url, exp, "paperD", {"oracle": ["goal"] * 4})
    registry.reports()  # the built-in providers first
    spec = registry.ReportSpec("Z", "9", "table", "regret", "paperD", _regret_table)
    monkeypatch.setitem(registry.REPORTS, "table:Z9", spec)
    return ("report", "--paper", "Z", "--table", "9", "--db", db_url, "-e", exp)


def test_a_frame_table_renders_in_every_format(frame_report):
    r = tram(*frame_report, columns=120)
    assert r.exit_code == 0, r.output
    text = r.stdout
    assert "Paper Z Table 9: regret after 100 episodes" in text
    assert "regret_mean" in text and "12.5" in text and "40.25" in text
    assert "paper: oracle" in text and "'paper:' rows are the thesis's values" in text
    assert "regret: cumulative over episodes" in text  # the table's notes
    assert "runs of experiment paperD's plan (profile quick) only" in text
    # our oracle's row, then the paper's, then the next of ours
    assert text.index("12.5") < text.index("paper: oracle") < text.index("40.25")

    md = tram(*frame_report, "-f", "md")
    assert md.exit_code == 0, md.output
    lines = md.stdout.splitlines()
    assert lines[0] == "**Paper Z Table 9: regret after 100 episodes**"
    assert lines[2] == "| agent | seeds | regret_mean | regret_seed_sd |"
    assert lines[4] == "| oracle | 1 | 12.5 | 1.5 |"
    assert lines[5] == "| *paper: oracle* | *—* | *11* | *—* |"  # labelled as the paper's
    assert lines[6] == "| ucb | 3 | 40.25 | — |"
    assert "_regret: cumulative over episodes_" in md.stdout

    tex = tram(*frame_report, "-f", "latex")
    assert tex.exit_code == 0, tex.output
    assert r"\caption{Paper Z Table 9: regret after 100 episodes." in tex.stdout
    assert r"\begin{tabular}{lrrr}" in tex.stdout
    assert r"agent & seeds & regret\_mean & regret\_seed\_sd \\" in tex.stdout
    assert r"\textit{paper: oracle} & \textit{--} & \textit{11} & \textit{--} \\" in tex.stdout
    assert "% regret: cumulative over episodes" in tex.stdout

    out = tram(*frame_report, "-f", "csv")
    assert out.exit_code == 0, out.output
    rows = list(csv.DictReader(io.StringIO(out.stdout)))
    assert [(r["source"], r["agent"]) for r in rows] == [
        ("ours", "oracle"),
        ("paper", "oracle"),
        ("ours", "ucb"),
    ]
    assert rows[0]["seeds"] == "1" and rows[2]["seeds"] == "3"  # whole numbers stay whole
    assert float(rows[1]["regret_mean"]) == 11.0 and rows[1]["seeds"] == ""
    assert "note: regret: cumulative over episodes" in out.stderr


def test_a_frame_table_without_rows_says_so(db_url, tmp_path, monkeypatch):
    exp = write_experiments(tmp_path, PLAN_TOML)
    open_store(db_url).close()  # a tram database with no runs
    registry.reports()
    empty = lambda ctx: FrameTable("regret", pd.DataFrame(columns=["agent", "regret"]))  # noqa: E731
    spec = registry.ReportSpec("Z", "9", "table", "regret", "paperD", empty)
    monkeypatch.setitem(registry.REPORTS, "table:Z9", spec)
    r = tram("report", "--table", "Z9", "--db", db_url, "-e", exp)
    assert r.exit_code == 1 and "no rows: regret has no finished runs" in r.output


def test_frame_table_columns_only_the_paper_has_come_last():
    t = FrameTable(
        "t",
        pd.DataFrame({"agent": ["a"], "x": [1.0]}),
        paper=pd.DataFrame({"agent": ["b"], "y": [2.0]}),
    )
    assert to_csv(t).splitlines() == ["source,agent,x,y", "ours,a,1.0,", "paper,b,,2.0"]


# --- learning curves in the run's metric unit ---------------------------------------------


def _train_run(store, key: str, summary: dict | None) -> None:
    row = {
        "key": key,
        "kind": "train",
        "experiment": "e",
        "agent": "ucb",
        "agent_kind": "dqn",
        "scenario": "s",
        "seed": 0,
        "thresholds": {},
        "config": {"k": key},
        "depends_on": None,
    }
    store.add_sweep("e", "quick", "sha", "c0ffee", [row])
    result = {"wall_time_s": 1.0, "metrics": [(1, "regret", 0.5), (2, "regret", 0.75)]}
    if summary is not None:
        result["summary"] = summary
    store.record_result(key, result, PROV)


@pytest.fixture
def xlabels(monkeypatch):
    """The x-axis labels of every figure saved."""
    seen: list[str] = []
    save = matplotlib.figure.Figure.savefig

    def savefig(self, *args, **kwargs):
        seen.extend(ax.get_xlabel() for ax in self.axes if ax.get_xlabel())
        return save(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return seen


@pytest.mark.parametrize(
    ("summary", "label", "column"),
    [
        ({"metric_unit": "episodes"}, "episodes", "episodes"),
        ({"env_steps": 2}, "environment steps", "env_steps"),  # recorded before the unit
        (None, "environment steps", "env_steps"),
    ],
)
def test_curves_label_the_x_axis_with_the_runs_metric_unit(
    db_url, tmp_path, xlabels, summary, label, column
):
    store = open_store(db_url)
    _train_run(store, "ab" * 32, summary)
    out = tmp_path / "curves.png"
    r = tram("report", "--curves", "abab", "--db", db_url, "-o", out, "-f", "csv")
    assert r.exit_code == 0, r.output
    assert xlabels == [label]
    header = out.with_suffix(".csv").read_text().splitlines()[0]
    assert header == f"run_key,agent,seed,{column},name,value"
    assert f"run_key,agent,seed,{column},name,value" in r.stdout  # -f csv: printed too
    with store.session() as s:  # the metrics table itself is unchanged: (step, name, value)
        assert s.query(Metric).count() == 2


def test_curves_of_runs_in_different_units_are_refused(db_url, tmp_path, xlabels):
    store = open_store(db_url)
    _train_run(store, "ab" * 32, {"metric_unit": "episodes"})
    _train_run(store, "cd" * 32, None)
    args = ("--curves", "abab", "--curves", "cdcd", "--db", db_url, "-o", tmp_path / "c.png")
    r = tram("report", *args)
    assert r.exit_code == 2
    text = " ".join(r.output.split())
    assert "different units (env_steps: cdcdcdcd; episodes: abababab)" in text
    assert xlabels == []


def test_train_output_says_env_steps_unless_told():
    from tram.contract.agents import TrainOutput

    assert TrainOutput(checkpoint="x").metric_unit == "env_steps"
    assert TrainOutput(checkpoint="x", metric_unit="episodes").metric_unit == "episodes"


# --- `tram eval`'s caption is the env kind's ----------------------------------------------

EVAL_TOML = """
[profiles.tiny]
eval_episodes = 4
eval_batch = 4
[scenarios.s]
env = "paperD"
params = { n_cars = 2 }
[agents.go]
kind = "always_take_way"
[experiments.scripted]
agents = ["go"]
scenarios = ["s"]
seeds = [0]
profile = "tiny"
"""


@pytest.mark.parametrize(
    ("caption", "shown"),
    [
        ("reference: Paper Z Fig. 3 (the fake kind's own figure)", "Paper Z Fig. 3"),
        ("", "outcomes at evaluation-time overrides"),  # a kind that names none
    ],
)
def test_eval_shows_the_env_kinds_caption(db_url, tmp_path, monkeypatch, caption, shown):
    fake = dataclasses.replace(envs.env_kinds()["paperD"], eval_caption=caption)
    monkeypatch.setitem(envs.ENV_KINDS, "paperD", fake)
    exp = write_experiments(tmp_path, EVAL_TOML)
    assert tram("db", "upgrade", "--db", db_url).exit_code == 0
    common = ("-x", "scripted", "-e", exp, "--db", db_url, "--workers", "0")
    outputs = {}
    for fmt in ("terminal", "md", "latex"):
        r = tram("eval", "--ood-speed", "10", *common, "-f", fmt, columns=200)
        assert r.exit_code == 0, r.output
        outputs[fmt] = " ".join(r.stdout.split())
        assert shown in outputs[fmt], fmt
        assert "Paper C Fig. 7" not in outputs[fmt], fmt


def test_paper_c_and_d_kinds_name_their_own_eval_captions():
    kinds = envs.env_kinds()
    assert kinds["paperC"].eval_caption.startswith("reference: Paper C Fig. 7 (collisions")
    assert kinds["paperD"].eval_caption and "Paper C Fig. 7" not in kinds["paperD"].eval_caption
