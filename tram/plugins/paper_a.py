"""Paper A: learning negotiation in intersections with short-term-goal actions (the STG env;
Paper B reuses it). Agents and reports come with later items of issue 18."""

from tram.contract.plugins import GymId, Plugin

STG_ID = "tram/PaperA-STG-v0"  # single crossing by default; params: crossings, d_cross, ...

PLUGIN = Plugin(
    name="paperA",
    description="Paper A: the short-term-goal intersection and its sliding-mode controller",
    env_modules=("tram.sim.stg.kind",),
    gym_ids=(GymId(STG_ID, "tram.sim.stg.env:STGEnv", "tram.sim.stg.vector_env:STGVecEnv"),),
    rng_blocks=(4,),  # tags 64-70
)
