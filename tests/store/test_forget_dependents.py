"""`tram forget` of a train run forgets the runs that depend on it (run_deps), so the next sweep
re-evaluates new weights; a checkpoint that is gone is refused before any job is claimed."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from tram.cli import app
from tram.errors import StoreError
from tram.store import open_store

TRAIN, EVAL, EVAL2, FIG, OTHER = "7" * 64, "e" * 64, "f" * 64, "9" * 64, "0" * 64
PROV = {"code_version": "abc", "code_dirty": False, "packages": {}, "host": "h"}


def _row(key, kind, agent="a"):
    return {
        "key": key,
        "kind": kind,
        "experiment": "x",
        "agent": agent,
        "agent_kind": "dqn",
        "scenario": "s",
        "seed": 0,
        "thresholds": {},
        "config": {"k": key[0]},
        "depends_on": None,
    }


@pytest.fixture
def store(store_url):
    """A train run with a checkpoint file, two evaluations of it, a run that depends on one
    evaluation (a chain), and an unrelated run; all done. On SQLite and on PostgreSQL."""
    st = open_store(store_url)
    rows = [_row(TRAIN, "train"), _row(EVAL, "eval"), _row(EVAL2, "eval"), _row(FIG, "eval")]
    rows.append(_row(OTHER, "train", agent="b"))
    deps = [(EVAL, TRAIN, "weights"), (EVAL2, TRAIN, "weights"), (FIG, EVAL, "reference")]
    st.add_sweep("x", "smoke", "sha", "abc", rows, deps=deps)
    ck = st.artifact_root / "t.pt"
    ck.parent.mkdir(parents=True, exist_ok=True)
    ck.write_bytes(b"weights")
    result = {"checkpoints": [{"path": "t.pt", "sha256": "0" * 64, "bytes": 7}]}
    st.record_result(TRAIN, result, PROV)
    for k in (EVAL, EVAL2, FIG, OTHER):
        st.record_result(k, {}, PROV)
    yield st
    st.close()


def test_dependents_are_found_through_chains_and_exclude_the_keys(store):
    assert store.dependents([TRAIN]) == sorted([EVAL, EVAL2, FIG])
    assert store.dependents([EVAL]) == [FIG]
    assert store.dependents([FIG, OTHER]) == []


def _tram(*args):
    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_forget_of_a_train_run_forgets_its_evaluations_and_says_so(store):
    url = store.url
    out = _tram("forget", "--key", TRAIN[:8], "--db", url)
    assert out.exit_code == 0, out.output
    assert "1 run matches and 3 runs that depend on them; rerun with --yes" in out.output
    assert len(store.statuses([TRAIN, EVAL, EVAL2, FIG, OTHER])) == 5  # nothing deleted yet
    out = _tram("forget", "--key", TRAIN[:8], "--yes", "--db", url)
    assert out.exit_code == 0, out.output
    text = " ".join(out.output.split())
    assert "forgot 1 run and 3 runs that depend on them and 1 checkpoint file" in text
    assert store.statuses([TRAIN, EVAL, EVAL2, FIG, OTHER]) == {OTHER: "done"}
    assert not (store.artifact_root / "t.pt").exists()


def test_forget_matching_nothing_says_so_without_suggesting_yes(store):
    out = _tram("forget", "--agent", "nosuch", "--db", store.url)
    assert out.exit_code == 0
    assert "no run matches" in out.output and "--yes" not in out.output


@pytest.mark.parametrize("command", ["runs", "forget"])
def test_an_unknown_run_kind_is_refused_with_the_valid_ones(store, command):
    out = _tram(command, "--kind", "bogus", "--db", store.url)
    assert out.exit_code == 2
    assert out.output.strip() == "error: unknown run kind 'bogus' (valid: train, eval)"
    assert len(store.statuses([TRAIN, EVAL, EVAL2, FIG, OTHER])) == 5


def test_a_missing_checkpoint_is_refused_naming_file_and_fix(store):
    (store.artifact_root / "t.pt").unlink()
    store.forget([EVAL2])  # a new evaluation of the train run is to run again
    new = [(EVAL2, TRAIN, "weights")]
    with pytest.raises(StoreError) as err:
        store.require_checkpoints(new, "x")
    assert err.value.problem == (
        f"checkpoint of train run {TRAIN[:12]} (a / s seed 0) is missing: "
        f"{store.artifact_root / 't.pt'}"
    )
    assert f"`tram forget --key {TRAIN[:12]} --yes`" in err.value.fix
    assert "`tram sweep x` retrains it" in err.value.fix
    store.require_checkpoints([(EVAL, TRAIN, "weights")], "x")  # done: it will not run
    store.require_checkpoints([(EVAL2, OTHER, "weights")], "x")  # no checkpoint recorded
