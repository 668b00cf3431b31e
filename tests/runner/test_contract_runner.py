"""Issue 16 item 3, the runner's side of the contract for papers that are not about driving:
trainings that start from other trainings (`train_from`), online learners with no evaluation
(`AgentKind.evaluates`), checkpoints of any shape (a numpy `.npz`, a directory) and the
provenance a run records (untracked plug-in files, the packages kinds declare).

Every kind here is a tiny numpy fake registered for one test (monkeypatch.setitem)."""

from __future__ import annotations

import json
import shutil
import subprocess
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import sweep_once, tram
from store_rows import PROV, RUN_ROW

from tests.conftest import sql_rows
from tram.config.experiments import parse_experiments
from tram.contract import agents, envs
from tram.contract.agents import AgentKind, TrainOutput
from tram.contract.envs import EnvKind, OutcomeSpec
from tram.errors import ConfigError, TramError
from tram.runner import jobs, provenance
from tram.runner.plan import plan
from tram.store.db import open_store


class TickEnv:
    """Every episode lasts two steps and ends "done" (code 1); same-step autoreset."""

    def __init__(self, num_envs: int):
        self.num_envs = num_envs
        self.idx = np.arange(num_envs)
        self.next = num_envs
        self.t = np.zeros(num_envs, np.int64)

    def reset(self, **kw):
        return np.zeros((self.num_envs, 1), np.float32), {"episode_index": self.idx.copy()}

    def step(self, actions):
        self.t += 1
        done = self.t >= 2
        info = {
            "outcome": np.where(done, 1, 0).astype(np.int8),
            "episode_index": self.idx.copy(),
            "episode_return": self.t.astype(float),
            "episode_steps": self.t.copy(),
            "episode_time": self.t.astype(float),
        }
        n = int(done.sum())
        self.idx[done] = self.next + np.arange(n)
        self.next += n
        self.t[done] = 0
        obs = np.zeros((self.num_envs, 1), np.float32)
        return obs, np.zeros(self.num_envs), done, np.zeros(self.num_envs, bool), info

    def close(self):
        pass


class Still:
    """Always action 0; it has read its checkpoint (a .npz or a directory) when built."""

    name, observation = "still", "plain"

    def __init__(self, weight: float):
        self.weight = weight

    def reset(self, new_episode, obs, info):
        pass

    def act(self, obs, info):
        return np.zeros(len(obs), np.int64)


def _weight_of(path: Path) -> float:
    """What a fake training wrote: w in a .npz, or the number in a directory's w.txt."""
    path = Path(path)
    if path.is_dir():
        return float((path / "w.txt").read_text())
    with np.load(path) as f:
        return float(f["w"])


def _np_train(
    params, train, *, env, env_params, seed, total_env_steps, checkpoint_path, sources=None, **_
):
    """np.savez adds .npz to the path it is handed: an artifact of its own suffix. With
    sources, w = seed + 100 x the sum of the sources' w (they are read, in their order)."""
    read = {role: [_weight_of(p) for p in paths] for role, paths in (sources or {}).items()}
    w = seed + 100.0 * sum(sum(v) for v in read.values()) if read else float(seed + 1)
    np.savez(checkpoint_path, w=np.array(w))
    return TrainOutput(
        checkpoint=Path(str(checkpoint_path) + ".npz"),
        metrics=[(total_env_steps, "w", w)],
        env_steps=total_env_steps,
        summary={"sources_read": read, "w": w},
    )


def _dir_train(params, train, *, seed, total_env_steps, checkpoint_path, **_):
    """A directory of files for a checkpoint."""
    d = Path(checkpoint_path)
    (d / "nested").mkdir(parents=True)
    (d / "w.txt").write_text(str(float(seed + 1)))
    (d / "nested" / "state.bin").write_bytes(bytes(range(8)))
    return TrainOutput(checkpoint=d, metrics=[(total_env_steps, "w", seed + 1.0)])


def _online_train(params, train, *, seed, total_env_steps, checkpoint_path, **_):
    """An online learner: its result is the curve it reports while it learns."""
    np.savez(checkpoint_path, counts=np.arange(3))
    curve = [(t, "regret", float(t) / (seed + 1)) for t in range(1, 4)]
    return TrainOutput(checkpoint=Path(f"{checkpoint_path}.npz"), metrics=curve, env_steps=3)


def _no_sources_train(params, train, *, checkpoint_path, **kw):
    raise AssertionError("never trained")


def _build(params, layout, checkpoint, thresholds, **kw):
    return Still(_weight_of(checkpoint))


def _kind(name: str, train, **kw) -> AgentKind:
    return AgentKind(
        name=name,
        description=name,
        trainable=True,
        resolve=lambda p, t: (dict(p), dict(t)),
        build=_build,
        observation=lambda p: "plain",
        env_kinds=("tick",),
        train=train,
        **kw,
    )


@pytest.fixture
def fakes(monkeypatch):
    env = EnvKind(
        name="tick",
        description="two-step episodes",
        resolve=lambda p: {"length": 2, **p},
        make_vec=lambda params, n, seed, obs: TickEnv(n),
        layout=lambda params, obs: None,
        outcomes=OutcomeSpec(codes={1: "done"}, success=("done",), terminal=("done",)),
        observations={"plain": "nothing"},
        packages=("rich",),
    )
    monkeypatch.setitem(envs.ENV_KINDS, "tick", env)
    for kind in (
        _kind("np_learner", _np_train, packages=("typer",)),
        _kind("dir_learner", _dir_train),
        _kind("online_learner", _online_train, evaluates=False),
        _kind("plain_learner", _no_sources_train),
        AgentKind(
            name="rule",
            description="no training",
            trainable=False,
            resolve=lambda p, t: (dict(p), dict(t)),
            build=lambda *a, **kw: Still(0.0),
            observation=lambda p: "plain",
            env_kinds=("tick",),
        ),
    ):
        monkeypatch.setitem(agents.AGENT_KINDS, kind.name, kind)


TOML = """
[profiles.tiny]
eval_episodes = 2
eval_batch = 2
train_env_steps = 10
[scenarios.task1]
env = "tick"
params = { length = 1 }
[scenarios.task2]
env = "tick"
params = { length = 3 }
[scenarios.target]
env = "tick"
[agents.src]
kind = "np_learner"
[agents.tgt]
kind = "np_learner"
train_from = { sources = [ { agent = "src", scenario = "task1" },
                           { agent = "src", scenario = "task2" } ] }
[agents.plain]
kind = "np_learner"
[agents.folder]
kind = "dir_learner"
[agents.online]
kind = "online_learner"
[agents.rule]
kind = "rule"
[experiments.transfer]
agents = ["tgt"]
scenarios = ["target"]
seeds = [0, 1]
profile = "tiny"
[experiments.plain]
agents = ["plain"]
scenarios = ["target"]
seeds = [0, 1]
profile = "tiny"
[experiments.folder]
agents = ["folder"]
scenarios = ["target"]
seeds = [0]
profile = "tiny"
[experiments.online]
agents = ["online", "rule"]
scenarios = ["target"]
seeds = [0, 1]
profile = "tiny"
"""


def _file(text: str = TOML):
    return parse_experiments(tomllib.loads(text), Path("experiments.toml"))


# --- train_from: a training that starts from other trainings -----------------------------


def test_a_training_depends_on_its_sources_of_the_same_seed_and_names_them_in_its_key(fakes):
    jobs_ = plan(_file(), "transfer")
    trains = {(j.agent, j.scenario, j.seed): j for j in jobs_ if j.kind == "train"}
    assert sorted(trains) == [
        ("src", "task1", 0),
        ("src", "task1", 1),
        ("src", "task2", 0),
        ("src", "task2", 1),
        ("tgt", "target", 0),
        ("tgt", "target", 1),
    ]
    for seed in (0, 1):
        tgt = trains[("tgt", "target", seed)]
        sources = [trains[("src", s, seed)].key for s in ("task1", "task2")]
        assert tgt.config["train_from"] == {"sources": sources}
        assert tgt.deps == tuple(("sources", k) for k in sources)
        assert tgt.dep_rows() == [(tgt.key, k, "sources") for k in sources]
        assert tgt.group is None and tgt.depends_on is None
    # sources come before the trainings that need them; the evaluation needs only its own
    order = [j.key for j in jobs_]
    assert all(order.index(d) < order.index(j.key) for j in jobs_ for _, d in j.deps)
    evals = [j for j in jobs_ if j.kind == "eval"]
    assert {j.deps for j in evals} == {
        (("weights", trains[("tgt", "target", s)].key),) for s in (0, 1)
    }
    # a training without train_from has no such key: every existing key stays what it was
    (plain,) = [j for j in plan(_file(), "plain") if j.kind == "train" and j.seed == 0]
    assert "train_from" not in plain.config and plain.deps == () and plain.group is not None


def test_the_second_stage_receives_the_first_stages_artifacts_and_reads_them(tmp_path, fakes):
    _, url, out = sweep_once(tmp_path, TOML, "transfer")
    assert "8 jobs: 0 already done, 8 ran" in out
    rows = sql_rows(url, "select agent, scenario, seed, summary from runs where kind = 'train'")
    summary = {(a, s, seed): json.loads(js) for a, s, seed, js in rows}
    for seed in (0, 1):
        src_w = [summary[("src", s, seed)]["w"] for s in ("task1", "task2")]
        assert src_w == [seed + 1.0, seed + 1.0]
        tgt = summary[("tgt", "target", seed)]
        assert tgt["sources_read"] == {"sources": src_w}  # it read both files, in order
        assert tgt["w"] == seed + 100.0 * sum(src_w)
    links = sql_rows(url, "select role, count(*) from run_deps group by role order by role")
    assert links == [("sources", 4), ("weights", 2)]
    paths = [p for (p,) in sql_rows(url, "select path from checkpoints")]
    assert len(paths) == 6 and all(p.endswith(".npz") for p in paths)
    # a second sweep has nothing to do: the keys (with their train_from edges) are stable
    r = tram("sweep", "transfer", "-e", tmp_path / "experiments.toml", "--db", url, "-w", "0")
    assert "8 already done, 0 ran" in r.output


def test_forgetting_a_source_forgets_the_trainings_from_it_and_their_evaluations(tmp_path, fakes):
    _, url, _ = sweep_once(tmp_path, TOML, "transfer")
    (key,) = [
        k
        for (k,) in sql_rows(
            url, "select key from runs where agent='src' and scenario='task1' and seed=0"
        )
    ]
    r = tram("forget", "--key", key[:16], "--yes", "--db", url)
    assert r.exit_code == 0, r.output
    assert "and 2 runs that depend on them" in r.output  # tgt seed 0's training and its eval
    left = sql_rows(url, "select agent, scenario, seed, kind from runs order by agent, scenario")
    assert ("tgt", "target", 0, "train") not in left and ("tgt", "target", 0, "eval") not in left
    assert ("tgt", "target", 1, "train") in left and ("src", "task2", 0, "train") in left
    files = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert len(files) == 4 and not [f for f in files if f.startswith(key)]


def test_a_missing_source_checkpoint_is_one_line(tmp_path, fakes):
    config = next(j.config for j in plan(_file(), "transfer") if j.kind == "train" and j.deps)
    dep = config["train_from"]["sources"][0]
    with pytest.raises(TramError, match=f"checkpoint of source run {dep[:12]} .* is missing"):
        jobs.run_train(config, "k", tmp_path, sources={"sources": [None, None]})


@pytest.mark.parametrize(
    ("agent_table", "message"),
    [
        (
            'kind = "np_learner"\ntrain_from = { sources = [ { agent = "nobody", scenario = "task1" } ] }',
            "'agents.x.train_from.sources[0].agent' names unknown agent 'nobody'",
        ),
        (
            'kind = "np_learner"\ntrain_from = { sources = [ { agent = "src", scenario = "mars" } ] }',
            "'agents.x.train_from.sources[0].scenario' names unknown scenario 'mars'",
        ),
        (
            'kind = "np_learner"\ntrain_from = { sources = [ { agent = "rule", scenario = "task1" } ] }',
            "'agents.x.train_from.sources[0].agent' names agent 'rule' of kind 'rule', "
            "which trains nothing",
        ),
        (
            'kind = "np_learner"\ntrain_from = { sources = [ { agent = "x", scenario = "task1" } ] }',
            "'agents.x.train_from' makes a cycle: x -> x",
        ),
        (
            'kind = "plain_learner"\ntrain_from = { sources = [ { agent = "src", scenario = "task1" } ] }',
            "'agents.x.train_from' is set, but agent kind 'plain_learner' takes no sources",
        ),
        (
            'kind = "rule"\ntrain_from = { sources = [ { agent = "src", scenario = "task1" } ] }',
            "'agents.x.train_from' is set, but agent kind 'rule' does not train",
        ),
        (
            'kind = "np_learner"\ntrain_from = { weights = [ { agent = "src", scenario = "task1" } ] }',
            "'agents.x.train_from.weights' is not a role name",
        ),
        (
            'kind = "np_learner"\ntrain_from = { sources = [] }',
            "'agents.x.train_from.sources' must be a non-empty array of sources",
        ),
        (
            'kind = "np_learner"\ntrain_from = { sources = [ { agent = "src" } ] }',
            "missing key 'agents.x.train_from.sources[0].scenario'",
        ),
        (
            'kind = "np_learner"\ntrain_from = { a = [ { agent = "src", scenario = "task1" } ], '
            'b = [ { agent = "src", scenario = "task1" } ] }',
            "'agents.x.train_from.b[0]' names agent 'src' on scenario 'task1' a second time",
        ),
    ],
)
def test_train_from_is_checked_at_load_in_one_line_naming_the_key(fakes, agent_table, message):
    with pytest.raises(ConfigError) as err:
        _file(TOML + f"\n[agents.x]\n{agent_table}\n")
    assert message in err.value.line() and "\n" not in err.value.line()


def test_a_cycle_through_other_agents_is_named(fakes):
    text = TOML.replace(
        '[agents.src]\nkind = "np_learner"',
        '[agents.src]\nkind = "np_learner"\n'
        'train_from = { warm = [ { agent = "tgt", scenario = "task1" } ] }',
    )
    with pytest.raises(ConfigError, match=r"makes a cycle: (src -> tgt -> src|tgt -> src -> tgt)"):
        _file(text)


# --- evaluates = False: an online learner's training is its result ----------------------


def test_an_online_learner_gets_no_evaluation_and_its_curve_is_recorded(tmp_path, fakes):
    jobs_ = plan(_file(), "online")
    assert sorted((j.agent, j.kind) for j in jobs_) == [
        ("online", "train"),
        ("online", "train"),
        ("rule", "eval"),
        ("rule", "eval"),
    ]
    exp, url, _ = sweep_once(tmp_path, TOML, "online")
    assert sql_rows(url, "select agent, kind, status from runs order by agent, kind") == [
        ("online", "train", "done"),
        ("online", "train", "done"),
        ("rule", "eval", "done"),
        ("rule", "eval", "done"),
    ]
    curve = sql_rows(
        url,
        "select m.step, m.value from metrics m join runs r on r.key = m.run_key "
        "where r.agent = 'online' and r.seed = 1 order by m.step",
    )
    assert curve == [(1, 0.5), (2, 1.0), (3, 1.5)]


def test_the_dry_run_shows_an_online_learner_without_evaluations(tmp_path, fakes):
    exp = tmp_path / "experiments.toml"
    exp.write_text(TOML)
    r = tram("sweep", "online", "-e", exp, "--db", f"sqlite:///{tmp_path / 'x.db'}", "--dry-run")
    assert r.exit_code == 0, r.output
    cells = [[c.strip() for c in line.split("│")[1:-1]] for line in r.output.splitlines()]
    table = {(c[0], c[2]) for c in cells if c and c[0] in ("online", "rule")}
    assert table == {("online", "train"), ("rule", "eval")}
    assert "learning online, the training is the result (no eval): online" in r.output
    assert not (tmp_path / "x.db").exists()


def test_an_online_learner_must_train():
    with pytest.raises(ValueError, match="evaluates=False .* needs trainable=True"):
        AgentKind(
            name="n",
            description="",
            trainable=False,
            resolve=lambda p, t: (p, t),
            build=lambda *a, **k: None,
            observation=lambda p: "plain",
            env_kinds=None,
            evaluates=False,
        )


# --- checkpoints of any shape -------------------------------------------------------------

TRAIN = {
    "job": "train",
    "agent": {"kind": "np_learner", "params": {}, "train": {}},
    "env": {"kind": "tick", "params": {}},
    "seed": 4,
    "total_env_steps": 5,
}


def test_a_numpy_checkpoint_keeps_its_suffix_staged_and_in_place(tmp_path, fakes):
    out = jobs.run_train(TRAIN, "k1", tmp_path, attempt="a1")
    (ck,) = out["checkpoints"]
    assert ck["path"] == "k1.npz" and ck["staged"] == "k1.a1.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k1.a1.npz"]
    assert ck["sha256"] == jobs.file_sha256(tmp_path / "k1.a1.npz")
    assert ck["bytes"] == (tmp_path / "k1.a1.npz").stat().st_size
    out = jobs.run_train(TRAIN, "k2", tmp_path)  # no attempt: straight to its place
    assert out["checkpoints"][0]["path"] == "k2.npz" and "staged" not in out["checkpoints"][0]
    assert _weight_of(tmp_path / "k2.npz") == 5.0


def test_a_torch_style_file_at_the_handed_path_is_still_key_dot_pt(tmp_path, fakes, monkeypatch):
    def write_exactly(params, train, *, checkpoint_path, **_):
        Path(checkpoint_path).write_bytes(b"weights")
        return TrainOutput(checkpoint=Path(checkpoint_path))

    monkeypatch.setitem(agents.AGENT_KINDS, "np_learner", _kind("np_learner", write_exactly))
    (ck,) = jobs.run_train(TRAIN, "k1", tmp_path, attempt="a1")["checkpoints"]
    assert (ck["path"], ck["staged"]) == ("k1.pt", "k1.a1.pt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k1.a1.pt"]


def test_a_kind_that_reports_another_path_is_one_line(tmp_path, fakes, monkeypatch):
    def elsewhere(params, train, *, checkpoint_path, **_):
        (tmp_path / "other.bin").write_bytes(b"x")
        return TrainOutput(checkpoint=tmp_path / "other.bin")

    monkeypatch.setitem(agents.AGENT_KINDS, "np_learner", _kind("np_learner", elsewhere))
    with pytest.raises(TramError, match="neither the path it was handed"):
        jobs.run_train(TRAIN, "k1", tmp_path)


def _dir_config():
    return {**TRAIN, "agent": {"kind": "dir_learner", "params": {}, "train": {}}}


def test_a_directory_checkpoint_is_staged_hashed_and_moved_into_place(tmp_path, fakes, monkeypatch):
    root = tmp_path / "ck"
    monkeypatch.setenv("TRAM_ARTIFACTS", str(root))
    store = open_store(f"sqlite:///{tmp_path / 'tram.db'}")
    key = "cd" * 32
    store.add_sweep("e", "p", "sha", "abc", [{**RUN_ROW, "kind": "train", "key": key}])
    out = jobs.run_train(_dir_config(), key, root, attempt="a1")
    (ck,) = out["checkpoints"]
    assert (ck["path"], ck["staged"]) == (key, f"{key}.a1")
    assert ck["bytes"] == len("5.0") + 8
    (root / key).mkdir()  # what an earlier recording left: replaced, not merged
    (root / key / "stale.txt").write_text("old")
    assert store.claim(key, "h:1:a1", "h")
    store.record_result(key, out, PROV, owner="h:1:a1")
    assert sorted(p.relative_to(root).as_posix() for p in root.rglob("*")) == [
        key,
        f"{key}/nested",
        f"{key}/nested/state.bin",
        f"{key}/w.txt",
    ]
    assert jobs.file_sha256(root / key) == ck["sha256"]
    jobs.verify_checkpoints({"weights": str(root / key)}, {"weights": ck["sha256"]})
    (root / key / "w.txt").write_text("6.0")
    with pytest.raises(TramError, match="is not the file run"):
        jobs.verify_checkpoints({"weights": str(root / key)}, {"weights": ck["sha256"]})
    store.close()


def test_a_directory_hash_covers_names_and_contents_in_sorted_order(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d, order in ((a, ("x", "y/z")), (b, ("y/z", "x"))):  # created in other orders
        for name in order:
            (d / name).parent.mkdir(parents=True, exist_ok=True)
            (d / name).write_bytes(name.encode())
    assert jobs.file_sha256(a) == jobs.file_sha256(b)
    (b / "x").rename(b / "w")
    (b / "w").write_bytes(b"x")  # same bytes, another name
    assert jobs.file_sha256(a) != jobs.file_sha256(b)


def test_a_swept_directory_checkpoint_is_evaluated_and_forget_removes_it(tmp_path, fakes):
    _, url, _ = sweep_once(tmp_path, TOML, "folder")
    ((path,),) = sql_rows(url, "select path from checkpoints")
    d = tmp_path / "checkpoints" / path
    assert d.is_dir() and (d / "nested" / "state.bin").exists() and "." not in path
    assert sql_rows(url, "select kind, status from runs order by kind") == [
        ("eval", "done"),
        ("train", "done"),
    ]
    r = tram("forget", "--agent", "folder", "--kind", "train", "--yes", "--db", url)
    assert r.exit_code == 0, r.output
    assert not d.exists() and sql_rows(url, "select count(*) from runs") == [(0,)]


# --- provenance -------------------------------------------------------------------------


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_an_untracked_file_under_tram_makes_the_code_version_dirty(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "tram").mkdir(parents=True)
    (repo / "tram" / "a.py").write_text("x = 1\n")
    (repo / ".gitignore").write_text("__pycache__/\n")

    def git(*args):
        out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else None

    git("init", "-q")
    git("add", ".")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "one")
    monkeypatch.setattr(provenance, "_git", git)

    def version():
        provenance.code_version.cache_clear()
        return provenance.code_version()

    try:
        sha, dirty = version()
        assert len(sha) == 40 and dirty is False
        (repo / "tram" / "__pycache__").mkdir()
        (repo / "tram" / "__pycache__" / "a.pyc").write_bytes(b"")  # ignored: still clean
        (repo / "notes.txt").write_text("elsewhere")  # untracked outside tram/: still clean
        assert version()[1] is False
        (repo / "tram" / "plugins").mkdir()
        (repo / "tram" / "plugins" / "paper_e.py").write_text("PLUGIN = None\n")
        assert version() == (sha, True)  # an uncommitted new plug-in
    finally:
        provenance.code_version.cache_clear()


def test_runs_record_the_versions_of_the_packages_their_kinds_declare(tmp_path, fakes):
    _, url, _ = sweep_once(tmp_path, TOML, "plain")
    for (packages,) in sql_rows(url, "select packages from runs"):
        packages = json.loads(packages)
        assert packages["rich"] == metadata.version("rich")  # the env kind's, every run
        assert packages["typer"] == metadata.version("typer")  # np_learner's, train and eval
        assert packages["numpy"] == np.__version__  # tram's own list, as before
    (tmp_path / "other").mkdir()
    _, url, _ = sweep_once(tmp_path / "other", TOML, "online")
    rule = [json.loads(p) for (p,) in sql_rows(url, "select packages from runs where agent='rule'")]
    assert rule and all("typer" not in p and "rich" in p for p in rule)


def test_plugin_packages_are_recorded_for_every_run(monkeypatch):
    from tram.contract import plugins

    monkeypatch.setattr(plugins, "packages", lambda: ("pluggy", "no-such-distribution-here"))
    provenance.package_versions.cache_clear()
    try:
        versions = provenance.package_versions()
    finally:
        provenance.package_versions.cache_clear()
    assert versions["pluggy"] == metadata.version("pluggy")
    assert "no-such-distribution-here" not in versions  # not installed: nothing to record


def test_run_provenance_adds_only_what_the_runs_kinds_declare(fakes):
    prov = {"code_version": "c", "code_dirty": False, "packages": {"numpy": "1"}, "host": "h"}
    both = provenance.run_provenance(prov, "np_learner", "tick")["packages"]
    assert both == {
        "numpy": "1",
        "typer": metadata.version("typer"),
        "rich": metadata.version("rich"),
    }
    assert provenance.run_provenance(prov, "rule", None) == prov
    assert prov["packages"] == {"numpy": "1"}  # the sweep's own stays as it was
