"""Paper A: learning negotiation in intersections with short-term-goal actions (the STG env,
which Paper B reuses; DQN and DRQN on the network of eqs. A.9-A.14)."""

from tram.contract.plugins import GymId, Plugin

STG_ID = "tram/PaperA-STG-v0"  # single crossing by default; params: crossings, d_cross, ...

PLUGIN = Plugin(
    name="paperA",
    description="Paper A: short-term-goal actions through a sliding-mode controller, DQN and DRQN",
    env_modules=("tram.sim.stg.kind",),
    agent_modules=("tram.agents.paper_a.kinds",),
    report_modules=("tram.report.paper_a.reports",),
    gym_ids=(GymId(STG_ID, "tram.sim.stg.env:STGEnv", "tram.sim.stg.vector_env:STGVecEnv"),),
    rng_blocks=(4,),  # tags 64-70
)
