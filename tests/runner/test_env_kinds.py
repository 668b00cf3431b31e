"""The env-kind contract: outcomes, per-episode values from env and agent, eval overrides."""

import dataclasses

import numpy as np
import pytest

from tram.contract import agents, envs
from tram.contract.envs import EnvKind, EvalOverride, OutcomeSpec
from tram.contract.rollout import evaluate
from tram.runner.jobs import run_eval


class CountdownEnv:
    """Episode i lasts 1 + i % 3 steps and ends "done" (code 1) if i is even, else "fail" (2);
    it reports the per-episode value "length" when it ends. Same-step autoreset."""

    def __init__(self, num_envs: int, seed: int = 0):
        self.num_envs = num_envs
        self.idx = np.arange(num_envs)
        self.next = num_envs
        self.t = np.zeros(num_envs, np.int64)

    def _info(self):
        return {"episode_index": self.idx.copy()}

    def reset(self, **kw):
        return np.zeros((self.num_envs, 1), np.float32), self._info()

    def step(self, actions):
        self.t += 1
        length = 1 + self.idx % 3
        done = self.t >= length
        outcome = np.where(done, np.where(self.idx % 2 == 0, 1, 2), 0).astype(np.int8)
        info = {
            "outcome": outcome,
            "episode_index": self.idx.copy(),
            "episode_return": self.t.astype(float),
            "episode_steps": self.t.copy(),
            "episode_time": 0.5 * self.t,
            "episode_values": {"length": length.astype(float)},
        }
        n = int(done.sum())
        self.idx[done] = self.next + np.arange(n)
        self.next += n
        self.t[done] = 0
        obs = np.zeros((self.num_envs, 1), np.float32)
        return obs, np.zeros(self.num_envs), done, np.zeros(self.num_envs, bool), info

    def close(self):
        pass


class ToyAgent:
    name, observation = "toy", "plain"

    def reset(self, new_episode, obs, info):
        pass

    def act(self, obs, info):
        return np.zeros(len(obs), np.int64)

    def episode_values(self, done, info):
        """The agent's own per-episode value: 10 x the episode index."""
        return {"agent_seen": 10.0 * np.asarray(info["episode_index"])}


@pytest.mark.parametrize("batch", [1, 4, 7])
def test_rollout_collects_env_and_agent_values_per_episode(batch):
    res = evaluate(ToyAgent(), lambda n: CountdownEnv(n), n_episodes=9, batch_size=batch)
    np.testing.assert_array_equal(res.index, np.arange(9))
    np.testing.assert_array_equal(res.values["length"], 1 + np.arange(9) % 3)
    np.testing.assert_array_equal(res.values["agent_seen"], 10.0 * np.arange(9))
    np.testing.assert_array_equal(res.steps, 1 + np.arange(9) % 3)


SPEC = OutcomeSpec(codes={1: "done", 2: "fail"}, success=("done",), terminal=("done", "fail"))


@pytest.fixture
def toy_kinds(monkeypatch):
    made = []

    def make_vec(params, n, seed, observation):
        made.append((dict(params), observation))
        return CountdownEnv(n, seed)

    env = EnvKind(
        name="toyx",
        description="countdown",
        resolve=dict,
        make_vec=make_vec,
        layout=lambda params, obs: None,
        outcomes=SPEC,
        observations={"plain": "nothing"},
        episode_values=("length",),
        eval_overrides={
            "speed": EvalOverride("a speed", 1.0, 5.0, apply=lambda p, v: {**p, "speed": v})
        },
    )
    agent = agents.AgentKind(
        name="toy_agent",
        description="",
        trainable=False,
        resolve=lambda p, t: (p, {}),
        build=lambda *a, **kw: ToyAgent(),
        observation=lambda p: "plain",
        env_kinds=("toyx",),
        episode_values=("agent_seen",),
    )
    monkeypatch.setitem(envs.ENV_KINDS, "toyx", env)
    monkeypatch.setitem(agents.AGENT_KINDS, "toy_agent", agent)
    return made, agent


CONFIG = {
    "agent": {"kind": "toy_agent", "params": {}},
    "env": {"kind": "toyx", "params": {}},
    "episode_seed": 3,
    "episodes": 6,
    "thresholds": {},
}


def test_eval_result_carries_labels_success_and_values(toy_kinds):
    made, _ = toy_kinds
    eps = run_eval(CONFIG, None, eval_batch=4)["episodes"]
    assert eps["outcome"] == ["done", "fail"] * 3
    assert eps["success"] == [True, False] * 3
    assert eps["values"] == {
        "agent_seen": [0.0, 10.0, 20.0, 30.0, 40.0, 50.0],
        "length": [1.0, 2.0, 3.0, 1.0, 2.0, 3.0],
    }
    assert made == [({}, "plain")]


def test_undeclared_episode_values_fail_the_job(toy_kinds, monkeypatch):
    _, agent = toy_kinds
    monkeypatch.setitem(
        agents.AGENT_KINDS, "toy_agent", dataclasses.replace(agent, episode_values=())
    )
    with pytest.raises(ValueError, match=r"\['agent_seen'\] are declared by neither"):
        run_eval(CONFIG, None, eval_batch=4)


def test_unknown_outcome_code_is_an_env_bug():
    with pytest.raises(ValueError, match="outcome code 7"):
        SPEC.label([1, 7])


def test_eval_overrides_apply_within_their_range(toy_kinds):
    made, _ = toy_kinds
    run_eval({**CONFIG, "eval_overrides": {"speed": 3.0}}, None, eval_batch=4)
    assert made[-1] == ({"speed": 3.0}, "plain")
    with pytest.raises(ValueError, match=r"outside the accepted range \[1, 5\]"):
        run_eval({**CONFIG, "eval_overrides": {"speed": 9.0}}, None, eval_batch=4)
    with pytest.raises(ValueError, match="no evaluation override 'warp'"):
        run_eval({**CONFIG, "eval_overrides": {"warp": 1.0}}, None, eval_batch=4)


def test_paper_d_ood_speed_fixes_every_surrounding_cars_desired_speed():
    kind = envs.env_kinds()["paperD"]
    params = kind.resolve({"n_cars": 2})
    ood = kind.apply_overrides(params, {"ood_speed": 15.0})
    assert ood["v_desired_min"] == ood["v_desired_max"] == 15.0
    assert {k: v for k, v in ood.items() if not k.startswith("v_desired")} == {
        k: v for k, v in params.items() if not k.startswith("v_desired")
    }
    env = kind.make_vec(ood, 2, 0, "observed")
    assert env.params.v_desired_min == env.params.v_desired_max == 15.0
    env.close()
    with pytest.raises(ValueError, match="outside the accepted range"):
        kind.apply_overrides(params, {"ood_speed": 0.5})


def test_paper_d_declares_its_contract():
    kind = envs.env_kinds()["paperD"]
    assert kind.outcomes.labels == ("goal", "safe_stop", "collision", "deadlock", "timeout")
    assert set(kind.outcomes.success) == {"goal", "safe_stop"}
    assert "timeout" not in kind.outcomes.terminal
    assert set(kind.observations) == {"observed", "oracle", "true"}
    lay = kind.layout(kind.resolve({"p_lim": 60.0}), "oracle")
    assert lay.car_features == 4
    scaler = kind.scaler(kind.resolve({"p_lim": 60.0}), lay)
    assert scaler.car_scale[0] == 60.0  # scales follow the scenario's own ranges


def test_an_env_kind_registers_once():
    kind = envs.env_kinds()["paperD"]
    assert envs.register_env_kind(kind) is kind  # idempotent for the same object
    with pytest.raises(ValueError, match="already registered"):
        envs.register_env_kind(dataclasses.replace(kind))


def test_rollout_runs_256_envs_by_default_and_times_the_rollout(monkeypatch):
    import tram.contract.rollout as rollout

    ticks = iter(range(10**6))

    class Clock:  # one tick per reading: no wall-clock assertion
        @staticmethod
        def perf_counter():
            return float(next(ticks))

    monkeypatch.setattr(rollout, "time", Clock)
    sizes = []

    def factory(n):
        sizes.append(n)
        return CountdownEnv(n)

    res = evaluate(ToyAgent(), factory, n_episodes=300)
    assert sizes == [256] and len(res) == 300
    assert res.wall_time_s == 1.0  # read once at the start and once at the end
