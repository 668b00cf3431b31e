"""The DQN family every driving paper trains (double DQN, the Fig. 2 network)."""

from tram.contract.plugins import Plugin

PLUGIN = Plugin(
    name="dqn",
    description="double DQN on any env kind with discrete actions",
    agent_modules=("tram.agents.dqn.kinds",),
)
