"""The toy paper's declaration: which modules register its parts, per layer."""

from tram.contract.plugins import GymId, Plugin

PLUGIN = Plugin(
    name="toy-chain",
    description="Chain MDP (5 states, slip p): PSRL against a forward rule",
    env_modules=("tram_toy_chain.env",),
    agent_modules=("tram_toy_chain.agents",),
    report_modules=("tram_toy_chain.reports",),
    gym_ids=(
        GymId("toychain/Chain-v0", "tram_toy_chain.env:ChainEnv", "tram_toy_chain.env:ChainVecEnv"),
    ),
    rng_blocks=(15,),
)
