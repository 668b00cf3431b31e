"""Longest jobs first, costs from recorded wall times, and the remaining-time estimate."""

from tram.runner.plan import Job
from tram.runner.schedule import CostModel, cost_model, priorities, remaining_seconds, units
from tram.store import open_store

PROV = {"code_version": "c", "code_dirty": False, "packages": {}, "host": "h"}


def job(key, kind="eval", agent_kind="always_yield", deps=(), **config):
    return Job(
        key=key * 64 if len(key) == 1 else key,
        kind=kind,
        experiment="e",
        agent=key,
        agent_kind=agent_kind,
        scenario="s",
        seed=0,
        config=config,
        deps=deps,
    )


def test_costs_come_from_recorded_runs_per_unit_and_exact_budget(db_url):
    store = open_store(db_url)
    rows = []
    for key, kind, agent_kind, cfg, wall in (
        ("a", "train", "qpf", {"total_env_steps": 1000}, 100.0),
        ("b", "train", "dqn", {"total_env_steps": 1000}, 10.0),
        ("c", "train", "dqn", {"total_env_steps": 4000}, 20.0),
        ("d", "eval", "qmdp", {"episodes": 100}, 50.0),
    ):
        rows.append(
            (
                key * 64,
                wall,
                {
                    "key": key * 64,
                    "kind": kind,
                    "experiment": "e",
                    "agent": key,
                    "agent_kind": agent_kind,
                    "scenario": "s",
                    "seed": 0,
                    "thresholds": {},
                    "config": cfg,
                    "depends_on": None,
                },
            )
        )
    store.add_sweep("e", "p", "sha", "c", [r for _, _, r in rows])
    for key, wall, _ in rows:
        store.record_result(key, {"wall_time_s": wall}, PROV)
    m = cost_model(store)
    # same agent kind and budget: that run's wall time
    assert m.seconds(job("x", "train", "dqn", total_env_steps=1000)) == 10.0
    # same kind, another budget: the median per-step rate (10/1000 and 20/4000) times the steps
    assert m.seconds(job("x", "train", "dqn", total_env_steps=2000)) == 2000 * (0.01 + 0.005) / 2
    assert m.seconds(job("x", "eval", "qmdp", episodes=10)) == 5.0
    # never recorded: the per-job-kind default
    assert m.seconds(job("x", "eval", "qid", episodes=100)) == 1.0


def test_longest_first_and_trainings_that_unlock_long_evaluations_go_first():
    model = CostModel(
        rate={
            ("qpf", "train"): 0.1,
            ("dqn", "train"): 0.01,
            ("qmdp", "eval"): 1.0,
            ("always_yield", "eval"): 0.001,
        }
    )
    short_train = job("t", "train", "dqn", total_env_steps=100)  # 1 s
    long_eval = job("l", "eval", "qmdp", deps=(("weights", "t" * 64),), episodes=50)  # 50 s
    long_train = job("q", "train", "qpf", total_env_steps=200)  # 20 s
    scripted = job("y", "eval", "always_yield", episodes=100)  # 0.1 s
    rank = priorities([scripted, long_train, short_train, long_eval], model)
    order = sorted(rank, key=lambda k: -rank[k])
    assert [k[0] for k in order] == ["t", "l", "q", "y"]


def test_remaining_time_spreads_work_over_slots_and_counts_running_jobs():
    model = CostModel(rate={("dqn", "train"): 1.0})
    pending = [
        job("a", "train", "dqn", total_env_steps=10),
        job("b", "train", "dqn", total_env_steps=30),
    ]
    running = [(job("c", "train", "dqn", total_env_steps=100), 0.0)]
    # 40 s pending + 100 - 20 = 80 s left of the running one, over 2 slots; never less than 80
    assert remaining_seconds(pending, running, model, slots=2, now=20.0) == 80.0
    assert remaining_seconds(pending, running, model, slots=1, now=20.0) == 120.0
    assert remaining_seconds([], [], model, slots=2, now=0.0) == 0.0


def test_units_are_env_steps_or_episodes_and_zero_when_the_config_lacks_them():
    assert units("train", {"total_env_steps": 100_000, "episodes": 5}) == 100_000.0
    assert units("eval", {"total_env_steps": 100_000, "episodes": 500}) == 500.0
    assert units("train", {}) == 0.0 and units("eval", {}) == 0.0


def test_a_fresh_database_starts_the_costliest_trainings_first():
    """Before any run is recorded the agent kinds' own estimates rank the trainings: QPF (a
    network over 100 particles a belief) before QID and the Oracle DQN at the same budget,
    however few gradient steps it takes; its estimate grows with them."""

    def train(key, agent_kind, ratio=1.0):
        agent = {"train": {"grad_steps_per_env_step": ratio}}
        return job(key, "train", agent_kind, total_env_steps=1000, agent=agent)

    model = CostModel()
    qpf, qid, dqn = train("q", "qpf", 0.1), train("i", "qid"), train("d", "dqn")
    rank = priorities([dqn, qid, qpf], model)
    assert [k[0] for k in sorted(rank, key=lambda k: -rank[k])] == ["q", "d", "i"]
    assert model.seconds(qpf) == 1000 * (0.4e-3 + 0.1 * 19e-3)
    assert model.seconds(train("q", "qpf", 1.0)) == 1000 * (0.4e-3 + 19e-3)
    assert model.seconds(dqn) == 1000 * (0.3e-3 + 0.7e-3)
    assert model.seconds(train("d", "dqn", 0.5)) < model.seconds(dqn)
    # a kind without its own estimate (scripted agents never train) takes the job default
    assert model.seconds(job("y", "train", "always_yield", total_env_steps=800)) == 1.0
    # once the kind has a recorded rate, that rate wins
    recorded = CostModel(rate={("qpf", "train"): 1e-4})
    assert recorded.seconds(qpf) == 1000 * 1e-4
