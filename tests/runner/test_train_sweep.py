"""A sweep with a trained agent: checkpoint recorded, eval depends on it, curves and Fig. 5."""

from pathlib import Path

from typer.testing import CliRunner

from tram.cli import app

TOML = """
[profiles.tiny]
eval_episodes = 12
eval_batch = 12
train_env_steps = 600
train.dqn = { learning_starts = 128, eps_decay_steps = 400, eval_every = 300, eval_episodes = 8, eval_batch = 8, num_envs = 8 }
[scenarios.paperD-1car]
env = "paperD"
params = { n_cars = 1 }
[scenarios.paperD-2cars]
env = "paperD"
params = { n_cars = 2 }
[agents.dqn]
kind = "dqn"
params = { observation = "observed" }
[experiments.density]
agents = ["dqn"]
scenarios = ["paperD-1car", "paperD-2cars"]
seeds = [0]
profile = "tiny"
"""


def test_train_then_eval_then_figures(sql, tmp_path, db_url):
    exp = tmp_path / "experiments.toml"
    exp.write_text(TOML)
    run = CliRunner().invoke
    r = run(app, ["sweep", "density", "-e", str(exp), "--db", db_url, "--workers", "0"])
    assert r.exit_code == 0, r.output
    rows = dict(sql(db_url, "select kind, count(*) from runs where status = 'done' group by kind"))
    assert rows == {"train": 2, "eval": 2}
    ((path, sha),) = sql(db_url, "select path, sha256 from checkpoints limit 1")
    # Stored relative to the artifact root beside the database (results/checkpoints).
    root = Path(db_url.removeprefix("sqlite:///")).parent / "checkpoints"
    assert not Path(path).is_absolute() and (root / path).exists() and len(sha) == 64
    names = {n for (n,) in sql(db_url, "select distinct name from metrics")}
    assert {"goal_rate", "collision_rate", "mean_return"} <= names
    # Evaluations consumed the checkpoints of their own training runs.
    deps = sql(
        db_url, "select e.depends_on, t.kind from runs e join runs t on t.key = e.depends_on"
    )
    assert len(deps) == 2 and all(kind == "train" for _, kind in deps)

    train_key = sql(db_url, "select key from runs where kind = 'train' limit 1")[0][0]
    out = tmp_path / "curves.png"
    r = run(app, ["report", "--curves", train_key[:10], "--db", db_url, "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 1000 and out.read_bytes()[:4] == b"\x89PNG"

    fig = tmp_path / "fig5.png"
    r = run(
        app,
        [
            "report",
            "--figure",
            "5",
            "--agent",
            "dqn",
            "--db",
            db_url,
            "-o",
            str(fig),
            "-f",
            "csv",
            "-e",
            str(exp),
        ],
    )
    assert r.exit_code == 0, r.output
    assert fig.read_bytes()[:4] == b"\x89PNG"
    lines = fig.with_suffix(".csv").read_text().splitlines()
    assert lines[0].startswith("n_cars,") and len(lines) == 3  # header + 1 and 2 cars


def test_missing_checkpoint_is_refused_before_any_job_is_claimed(sql, tmp_path, db_url):
    exp = tmp_path / "experiments.toml"
    exp.write_text(
        TOML.replace('scenarios = ["paperD-1car", "paperD-2cars"]', 'scenarios = ["paperD-1car"]')
    )
    run = CliRunner().invoke
    r = run(app, ["sweep", "density", "-e", str(exp), "--db", db_url, "--workers", "0"])
    assert r.exit_code == 0, r.output
    (path,) = sql(db_url, "select path from checkpoints")[0]
    (Path(db_url.removeprefix("sqlite:///")).parent / "checkpoints" / path).unlink()
    # A new evaluation budget makes a new eval job that needs the (now missing) checkpoint.
    exp.write_text(exp.read_text().replace("eval_episodes = 12", "eval_episodes = 10", 1))
    before = sql(db_url, "select key, status from runs order by key")
    r = run(app, ["sweep", "density", "-e", str(exp), "--db", db_url, "--workers", "0"])
    assert r.exit_code == 2, r.output
    (key,) = sql(db_url, "select run_key from checkpoints")[0]
    line = " ".join(r.output.split())  # the terminal may wrap the one line
    assert f"checkpoint of train run {key[:12]}" in line and "missing: " in line
    assert f"tram forget --key {key[:12]} --yes" in line and "tram sweep density" in line
    assert sql(db_url, "select key, status from runs order by key") == before  # no job claimed
    assert sql(db_url, "select count(*) from sweeps") == [(1,)]  # not even the sweep recorded


BELIEF_TOML = """
[profiles.tiny]
eval_episodes = 8
eval_batch = 8
train_env_steps = 400
train.dqn = { learning_starts = 128, eps_decay_steps = 300, eval_every = 400, eval_episodes = 4, eval_batch = 4, num_envs = 8 }
[scenarios.paperD-4cars]
env = "paperD"
params = { n_cars = 4 }
[agents.oracle]
kind = "dqn"
params = { observation = "oracle" }
[agents.qmdp-ie]
kind = "qmdp_ie"
weights_from = "oracle"
[experiments.fig8]
agents = ["qmdp-ie"]
scenarios = ["paperD-4cars"]
seeds = [0]
profile = "tiny"
thresholds = { zeta_threshold = [0.5, 0.7, 0.9] }
"""


def test_threshold_axis_reuses_one_checkpoint_and_draws_figures_6_and_8(sql, tmp_path, db_url):
    exp = tmp_path / "experiments.toml"
    exp.write_text(BELIEF_TOML)
    run = CliRunner().invoke
    r = run(app, ["sweep", "fig8", "-e", str(exp), "--db", db_url, "--workers", "0"])
    assert r.exit_code == 0, r.output
    # One training (the Oracle's), three evaluations that all use its checkpoint.
    assert dict(sql(db_url, "select kind, count(*) from runs group by kind")) == {
        "train": 1,
        "eval": 3,
    }
    assert sql(db_url, "select count(distinct depends_on) from runs where kind = 'eval'") == [(1,)]
    # The belief agent's filter quality is stored with its evaluation.
    assert (
        sql(
            db_url,
            "select count(*) from metrics m join runs r on r.key = m.run_key "
            "where r.kind = 'eval' and m.name = 'intention_brier'",
        )[0][0]
        > 0
    )
    fig8 = tmp_path / "fig8.png"
    r = run(
        app,
        [
            "report",
            "--figure",
            "8",
            "--db",
            db_url,
            "-o",
            str(fig8),
            "-e",
            str(exp),
            "--experiment",
            "fig8",
        ],
    )
    assert r.exit_code == 0, r.output
    assert fig8.read_bytes()[:4] == b"\x89PNG"
    assert len(fig8.with_suffix(".csv").read_text().splitlines()) == 4
    r = run(
        app,
        ["report", "--belief", "--db", db_url, "-f", "csv", "-e", str(exp), "--experiment", "fig8"],
    )
    assert r.exit_code == 0, r.output
    header, *rows = r.output.strip().splitlines()
    assert header.startswith("agent,age_s,runs,car_steps") and "brier" in header
    assert rows and all(row.startswith("qmdp-ie,") for row in rows)
    fig6 = tmp_path / "fig6.png"
    r = run(
        app,
        [
            "report",
            "--figure",
            "6",
            "--agent",
            "qmdp-ie",
            "--db",
            db_url,
            "-o",
            str(fig6),
            "-e",
            str(exp),
            "--experiment",
            "fig8",
        ],
    )
    assert r.exit_code == 0, r.output
    assert fig6.read_bytes()[:4] == b"\x89PNG"


def test_checkpoints_are_found_from_another_directory_and_after_a_move(sql, tmp_path):
    """The artifact root is recorded in the database, checkpoints relative to it (issue 7.9)."""
    import shutil
    import subprocess
    import sys

    exp = tmp_path / "experiments.toml"
    exp.write_text(
        TOML.replace('scenarios = ["paperD-1car", "paperD-2cars"]', 'scenarios = ["paperD-1car"]')
    )
    (tmp_path / "a").mkdir()
    cmd = [
        sys.executable,
        "-m",
        "tram.cli",
        "sweep",
        "density",
        "-e",
        str(exp),
        "--db",
        "sqlite:///results/tram.db",
        "--workers",
        "0",
    ]
    r = subprocess.run(cmd, cwd=tmp_path / "a", capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    # Move the whole results folder elsewhere; a new evaluation job must load the checkpoint.
    shutil.move(tmp_path / "a" / "results", tmp_path / "moved")
    exp.write_text(exp.read_text().replace("eval_episodes = 12", "eval_episodes = 10", 1))
    db = f"sqlite:///{tmp_path / 'moved' / 'tram.db'}"
    r = CliRunner().invoke(app, ["sweep", "density", "-e", str(exp), "--db", db, "--workers", "0"])
    assert r.exit_code == 0, r.output
    assert "1 already done, 1 ran" in r.output
    assert sql(db, "select count(*) from runs where kind = 'eval' and status = 'done'") == [(2,)]
