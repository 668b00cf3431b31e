"""The tram CLI run in process, as every test module calls it (typer's CliRunner)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from tram.cli import app

#: Three scripted agents on a two-car Paper D scenario: a sweep of seconds for runner and store
#: tests (format with episodes, seeds and eval_batch).
SCRIPTED_TOML = """
[profiles.tiny]
eval_episodes = {episodes}
eval_batch = {eval_batch}
[scenarios.s]
env = "paperD"
params = {{ n_cars = 2 }}
[agents.yield]
kind = "always_yield"
[agents.go]
kind = "always_take_way"
[agents.gap]
kind = "time_gap"
[experiments.e]
agents = ["yield", "go", "gap"]
scenarios = ["s"]
seeds = {seeds}
profile = "tiny"
"""


def tram(*args, columns: int | None = None):
    """`tram ARGS` in this process (paths and numbers are passed as text); `columns` sets the
    terminal width the output is laid out for."""
    env = {"COLUMNS": str(columns)} if columns else None
    return CliRunner().invoke(app, [str(a) for a in args], env=env, catch_exceptions=False)


def sweep_once(folder: Path, toml: str, experiment: str, columns: int | None = None):
    """Write `toml` as folder/experiments.toml and sweep `experiment` in process onto
    folder/tram.db; returns (experiments path, database URL, the sweep's output)."""
    exp = folder / "experiments.toml"
    exp.write_text(toml)
    url = f"sqlite:///{folder / 'tram.db'}"
    r = tram("sweep", experiment, "-e", exp, "--db", url, "--workers", "0", columns=columns)
    assert r.exit_code == 0, r.output
    return exp, url, r.output
