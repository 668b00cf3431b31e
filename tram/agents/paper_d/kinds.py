"""Paper D's agent kinds: the scripted baselines and the belief-state agents (sec. 3.3).

tram.agents.paper_d.belief_agents imports torch (about a second): it is loaded only when a
kind is used, so validating experiments.toml stays fast.
"""

from __future__ import annotations

from collections.abc import Callable

from tram.agents.dqn.kinds import dqn_step_cost
from tram.agents.scripted_kind import scripted_kind
from tram.contract.agents import AgentKind, TrainOutput, register_agent_kind

# The scripted rules read Paper D's observation features and actions (take way / yield).
for _name, _cls, _what in (
    ("always_take_way", "AlwaysTakeWay", "always choose take way (a = a_free, eq. D.10)"),
    ("always_yield", "AlwaysYield", "always choose yield (stop at the intersection, eq. D.9)"),
    (
        "time_gap",
        "TimeGapRule",
        "take way only if no observed car's arrival window overlaps ego's",
    ),
):
    register_agent_kind(
        scripted_kind(_name, f"tram.agents.paper_d.scripted.{_cls}", _what, env_kinds=("paperD",))
    )


def _belief():
    import tram.agents.paper_d.belief_agents as belief

    return belief


def _belief_kind(
    name: str,
    description: str,
    trainable: bool,
    thresholds: tuple = (),
    uses_weights_from: bool = False,
    threshold_ranges: dict | None = None,
    train_step_cost: Callable[[dict], float] | None = None,
) -> AgentKind:
    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        return _belief()._resolver(trainable)(params, train)

    def build(*args, **kwargs):
        return _belief()._build(name)(*args, **kwargs)

    def train_fn(*args, **kwargs) -> TrainOutput:
        return _belief()._train(name)(*args, **kwargs)

    # The particle filter tracks Paper D's intersection cars (IDM with two intentions).
    return AgentKind(
        name=name,
        description=description,
        trainable=trainable,
        resolve=resolve,
        build=build,
        observation=lambda params: "observed",
        env_kinds=("paperD",),
        thresholds=thresholds,
        threshold_ranges=threshold_ranges or {},
        train=train_fn if trainable else None,
        uses_weights_from=uses_weights_from,
        train_family="dqn" if trainable else None,
        train_step_cost=train_step_cost,
        preload=("tram.agents.paper_d.belief_agents", "tram.agents.dqn.train"),
    )


for _kind in (
    _belief_kind(
        "qpf",
        "QPF: DQN over the whole particle set, mean layer (Paper D Fig. 3)",
        trainable=True,
        train_step_cost=dqn_step_cost(0.4e-3, 19e-3),  # 100 particles a belief
    ),
    _belief_kind(
        "qid",
        "QID: DQN on the observation plus the intention marginal (D.19)",
        trainable=True,
        train_step_cost=dqn_step_cost(0.3e-3, 0.6e-3),
    ),
    _belief_kind(
        "qmdp",
        "QMDP: Oracle DQN weights on every particle, Q averaged (D.20)",
        trainable=False,
        uses_weights_from=True,
    ),
    _belief_kind(
        "qmdp_ie",
        "QMDP-IE: Oracle DQN weights on the thresholded intention estimate (D.21)",
        trainable=False,
        thresholds=("zeta_threshold",),
        threshold_ranges={"zeta_threshold": (0.0, 1.0)},  # a probability (eq. D.21)
        uses_weights_from=True,
    ),
):
    register_agent_kind(_kind)
