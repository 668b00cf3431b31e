"""Issue 16: a paper plugs in from its own modules, with no edit to a file of tram/.

The proof is a toy non-driving paper outside the package (tests/tram_toy_chain: a Chain MDP env
kind, a scripted kind and a PSRL kind that learns online, a regret table and figure), found
through $TRAM_PLUGINS: a sweep and its reports work end to end, in worker processes too.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_helpers import tram

from tests.conftest import ROOT, sql_rows
from tram.contract import agents, envs, plugins
from tram.errors import TramError
from tram.report import registry

TESTS = Path(__file__).resolve().parent
PLUGIN = "tram_toy_chain.plugin"

TOML = """
[profiles.tiny]
eval_episodes = 6
eval_batch = 3
train_env_steps = 400
[scenarios.chain]
env = "toy-chain"
params = { slip = 0.2 }
[agents.forward]
kind = "chain_forward"
[agents.psrl]
kind = "chain_psrl"
train = { prior = 1.0 }
[experiments.toy]
agents = ["forward", "psrl"]
scenarios = ["chain"]
seeds = [0, 1]
profile = "tiny"
"""


@pytest.fixture
def toy(monkeypatch):
    """The toy plug-in declared through $TRAM_PLUGINS; every registry as it was afterwards."""
    saved = (dict(envs.ENV_KINDS), dict(agents.AGENT_KINDS), dict(registry.REPORTS))
    monkeypatch.setenv(plugins.ENV_VAR, PLUGIN)
    _forget_toy_modules()  # so that loading a layer registers its kinds again
    plugins.reset()
    yield
    plugins.reset()
    _forget_toy_modules()
    for live, old in zip((envs.ENV_KINDS, agents.AGENT_KINDS, registry.REPORTS), saved):
        live.clear()
        live.update(old)


def _forget_toy_modules() -> None:
    for name in [m for m in sys.modules if m.split(".")[0] == "tram_toy_chain"]:
        del sys.modules[name]


def _env() -> dict:
    return {
        **os.environ,
        plugins.ENV_VAR: PLUGIN,
        "PYTHONPATH": os.pathsep.join([str(TESTS), str(ROOT)]),
    }


def test_the_toy_paper_sweeps_and_reports_with_no_file_of_tram_naming_it(tmp_path, toy):
    exp = tmp_path / "experiments.toml"
    exp.write_text(TOML)
    url = f"sqlite:///{tmp_path / 'tram.db'}"
    cmd = [sys.executable, "-m", "tram.cli", "sweep", "toy", "-e", exp, "--db", url, "-w", "1"]
    out = subprocess.run(
        list(map(str, cmd)), env=_env(), capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stdout + out.stderr
    # PSRL learns online: its training is its result, no evaluation job; the rule is evaluated
    assert sql_rows(url, "select agent, kind, status from runs order by agent, kind, seed") == [
        ("forward", "eval", "done"),
        ("forward", "eval", "done"),
        ("psrl", "train", "done"),
        ("psrl", "train", "done"),
    ]
    assert sql_rows(url, "select distinct outcome from episodes") == [("horizon",)]
    summaries = [
        json.loads(s) for (s,) in sql_rows(url, "select summary from runs where kind = 'train'")
    ]
    assert all(s["torch_in_worker"] is False for s in summaries)  # a numpy paper's workers
    assert all(s["metric_unit"] == "episodes" for s in summaries)
    paths = [p for (p,) in sql_rows(url, "select path from checkpoints")]
    assert len(paths) == 2 and all(p.endswith(".npz") for p in paths)
    assert all((tmp_path / "checkpoints" / p).exists() for p in paths)

    for fmt in ("terminal", "md", "latex", "csv"):
        r = tram("report", "--paper", "Z", "--table", "1", "-e", exp, "--db", url, "-f", fmt)
        assert r.exit_code == 0, r.output
        assert "psrl" in r.output and "regret" in r.output, (fmt, r.output)
    png = tmp_path / "regret.png"
    r = tram("report", "--paper", "Z", "--figure", "1", "-e", exp, "--db", url, "-o", png)
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 1000
    r = tram("report", "--list")
    assert "cumulative regret" in r.output


def test_no_file_of_tram_names_the_toy_paper():
    named = [
        p
        for p in (ROOT / "tram").rglob("*.py")
        if "toy-chain" in p.read_text() or "tram_toy_chain" in p.read_text()
    ]
    assert named == []


def test_gymnasium_ids_come_from_the_declaration(toy):
    import gymnasium as gym

    from tram.sim.registration import register

    register()
    env = gym.make("toychain/Chain-v0")
    obs, _ = env.reset(seed=3)
    assert obs.tolist() == [1.0, 0.0, 0.0, 0.0, 0.0]
    gym.registry.pop("toychain/Chain-v0")


def test_an_entry_point_declares_a_plugin(monkeypatch, toy):
    monkeypatch.delenv(plugins.ENV_VAR)
    ep = importlib.metadata.EntryPoint(name="toy", value=PLUGIN, group=plugins.ENTRY_POINT_GROUP)
    real = importlib.metadata.entry_points
    monkeypatch.setattr(
        importlib.metadata,
        "entry_points",
        lambda **kw: [ep] if kw.get("group") == plugins.ENTRY_POINT_GROUP else real(**kw),
    )
    plugins.reset()
    assert "toy-chain" in plugins.plugins()
    assert "toy-chain" in envs.env_kinds() and "chain_psrl" in agents.agent_kinds()


def test_a_declaration_that_is_missing_or_not_a_plugin_is_one_line(monkeypatch, toy):
    monkeypatch.setenv(plugins.ENV_VAR, "no_such_module_anywhere")
    plugins.reset()
    with pytest.raises(TramError, match="cannot be imported"):
        plugins.plugins()
    monkeypatch.setenv(plugins.ENV_VAR, "json")
    plugins.reset()
    with pytest.raises(TramError, match="defines no PLUGIN"):
        plugins.plugins()


def test_two_plugins_claiming_one_rng_block_are_refused(tmp_path, monkeypatch, toy):
    (tmp_path / "greedy_plugin.py").write_text(
        "from tram.contract.plugins import Plugin\nPLUGIN = Plugin(name='greedy', rng_blocks=(15,))\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv(plugins.ENV_VAR, f"{PLUGIN},greedy_plugin")
    plugins.reset()
    with pytest.raises(TramError, match="both claim counter-RNG block 15"):
        plugins.plugins()


def test_the_contract_imports_no_paper_and_no_layer_above_it():
    code = (
        "import sys, json\n"
        "import tram.contract.envs, tram.contract.agents, tram.contract.rollout, "
        "tram.contract.plugins\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith('tram'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    loaded = json.loads(out.stdout)
    assert {m.split(".")[1] for m in loaded if "." in m} <= {"contract", "errors", "sim", "plugins"}
    assert not [m for m in loaded if m.startswith(("tram.sim.paper", "tram.agents", "tram.runner"))]


def test_the_layers_and_acyclic_contracts_hold():
    """import-linter's contracts (pyproject.toml): no import runs up a layer, no circle."""
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    out = subprocess.run([str(exe)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:]
    assert "2 kept, 0 broken" in out.stdout
