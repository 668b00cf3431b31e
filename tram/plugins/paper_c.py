"""Paper C: Ensemble RPF with the confidence criterion on single and bidirectional crossings."""

from tram.contract.plugins import GymId, Plugin

PAPER_C_ID = "tram/PaperC-Intersection-v0"  # single or bidirectional crossing (Paper C)

PLUGIN = Plugin(
    name="paperC",
    description="Paper C: Ensemble RPF, the c_v criterion and its fallback, out-of-distribution speeds",
    env_modules=("tram.sim.paper_c.kind",),
    agent_modules=("tram.agents.ensemble.kinds",),
    report_modules=("tram.report.paper_c.reports",),
    gym_ids=(
        GymId(
            PAPER_C_ID, "tram.sim.paper_c.env:PaperCEnv", "tram.sim.paper_c.vector_env:PaperCVecEnv"
        ),
    ),
    rng_blocks=(2,),  # tags 32-38
)
