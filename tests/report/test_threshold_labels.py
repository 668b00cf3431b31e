"""What a user reads about thresholds, end to end at a tiny Paper C budget: one label per row
that tells 0.2, inf and auto apart (with what auto resolved to) in `tram eval`, `tram report
--paper C --table 1`, `tram runs` and the progress lines; CSV cells ASCII, empty where a row has
no threshold, counts as integers."""

from __future__ import annotations

import csv
import functools
import io
import json

import cli_helpers
import pytest

from tests.conftest import sql_rows
from tram.report.labels import threshold_label

TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
train_env_steps = 320
train.rpf = { members = 2, num_envs = 8, learning_starts = 160, batch_size = 16, replay_size = 1_000, target_update = 50, grad_steps_per_env_step = 0.1, eval_every = 320, eval_episodes = 4, eval_batch = 4 }
train.dqn = { learning_starts = 160, eps_decay_steps = 200, eval_every = 320, eval_episodes = 4, eval_batch = 4 }
[scenarios.paperC]
env = "paperC"
[agents.rpf]
kind = "rpf"
[agents.dqn-c]
kind = "dqn"
params = { observation = "observed" }
[experiments.paperC]
agents = ["rpf", "dqn-c"]
scenarios = ["paperC"]
seeds = [0]
profile = "tiny"
thresholds = { c_v_safe = [0.2, inf, "auto"] }
"""
tram = functools.partial(cli_helpers.tram, columns=80)  # a narrow terminal unless a test says


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    return cli_helpers.sweep_once(tmp_path_factory.mktemp("labels"), TOML, "paperC", 80)


@pytest.fixture(scope="module")
def resolved(swept):
    """The auto threshold's value, from the run's stored summary (not from any label)."""
    _, db, _ = swept
    ((summary,),) = sql_rows(db, "select summary from runs where thresholds like '%c_v_safe_auto%'")
    return json.loads(summary)["resolved_thresholds"]["c_v_safe"]


def test_labels_short_and_long():
    auto = {"c_v_safe_auto": 99.0, "c_v_safe_auto_episodes": 20.0}
    got = {"c_v_safe": [13.9, 0.5]}
    assert threshold_label({"c_v_safe": 0.2}, short=True) == "c_v<0.2"
    assert threshold_label({"c_v_safe": float("inf")}, short=True) == "no criterion"
    assert threshold_label(auto, got, short=True) == "auto p99→13.9/0.5"
    assert threshold_label(auto, short=True) == "auto p99"
    assert threshold_label({"zeta_threshold": 0.9}, short=True) == "zeta=0.9"
    assert threshold_label(auto, got) == "c_v_safe=auto p99 (n=20) → 13.9/0.5"
    assert threshold_label(auto, got, ascii=True) == "c_v_safe=auto p99 (n=20) -> 13.9/0.5"
    assert threshold_label({"c_v_safe": float("inf")}) == "c_v_safe=inf"
    assert threshold_label({}) == "" and threshold_label(None, empty="—") == "—"


def test_progress_lines_name_the_thresholds(swept):
    _, _, out = swept
    lines = [ln for ln in out.splitlines() if ln.startswith("done eval rpf")]
    assert len(lines) == 3 and len({ln.split(" (")[0] for ln in lines}) == 3, lines
    for word in ("c_v<0.2", "no criterion", "auto p99"):
        assert sum(word in ln for ln in lines) == 1, (word, lines)


def _rpf_cells(text: str) -> list[str]:
    """The agent cells of the rpf rows: the lines from `rpf` to the row's blank line."""
    cells, cur = [], None
    for line in text.splitlines():
        first = line.split("  ")[0].strip()
        if line.startswith("rpf "):
            cur = [first]
            cells.append(cur)
        elif cur is not None and line.strip() and not line.startswith(" "):
            cur.append(first)
        else:
            cur = None
    return [" ".join(c) for c in cells]


def test_eval_table_at_80_columns_tells_thresholds_apart(swept, resolved):
    exp, db, _ = swept
    r = tram("eval", "--ood-speed", "10", "-e", exp, "--db", db, "--workers", "0")
    assert r.exit_code == 0, r.output
    table = r.stdout
    assert "…" not in table and max(map(len, table.splitlines())) <= 80, table
    cells = _rpf_cells(table)
    assert len(cells) == 3 and len(set(cells)) == 3, cells
    assert any("c_v<0.2" in c for c in cells) and any("no criterion" in c for c in cells)
    (auto,) = [c for c in cells if "auto" in c]
    assert f"autop99→{resolved:.3g}" in auto.replace(" ", ""), auto  # folded or not

    r = tram("eval", "--ood-speed", "10", "-e", exp, "--db", db, "--workers", "0", "-f", "csv")
    assert r.stdout.isascii(), r.stdout
    recs = list(csv.DictReader(io.StringIO(r.stdout)))
    by = {x["agent"] + "|" + x["thresholds"]: x for x in recs}
    assert set(by) == {
        "dqn-c|",
        "rpf|c_v_safe=0.2",
        "rpf|c_v_safe=inf",
        f"rpf|c_v_safe=auto p99 (n=8) -> {resolved:.3g}",
    }
    assert all(x["seeds"] == "1" and x["episodes"] == "8" for x in recs)


def test_paper_c_table_1_labels_auto_with_its_resolved_value(swept, resolved):
    exp, db, _ = swept
    r = tram("report", "--paper", "C", "--table", "1", "-e", exp, "--db", db)
    assert r.exit_code == 0, r.output
    assert "c_v_safe_auto" not in r.output  # the internal axes
    assert f"auto p99→{resolved:.3g}" in r.output
    assert "no criterion" in r.output and "c_v<0.2" in r.output
    r = tram("report", "--paper", "C", "--table", "1", "-e", exp, "--db", db, "-f", "csv")
    assert r.stdout.isascii(), r.stdout
    thr = sorted(x["thresholds"] for x in csv.DictReader(io.StringIO(r.stdout)))
    assert thr == [
        "",
        "c_v_safe=0.2",
        f"c_v_safe=auto p99 (n=8) -> {resolved:.3g}",
        "c_v_safe=inf",
    ]


def test_runs_show_short_labels_and_wide_truncates_nothing(swept, resolved):
    _, db, _ = swept
    r = tram("runs", "--db", db, "--kind", "eval")
    assert r.exit_code == 0, r.output
    for word in ("c_v<0.2", "no criterion", f"auto p99→{resolved:.3g}"):
        assert word in r.output, (word, r.output)
    wide = tram("runs", "--db", db, "--wide")
    assert "…" not in wide.output, wide.output
    words = wide.output.split()
    for word in ("eval", "train", "done", '"c_v_safe_auto_episodes":', "Infinity}"):
        assert word in words, word  # whole, not cut to fit 80 columns
    keys = [k for (k,) in sql_rows(db, "select key from runs")]
    assert all(k[:12] in words for k in keys)
