"""Paper D: intersections whose drivers' intentions are hidden; belief-state agents."""

from tram.contract.plugins import GymId, Plugin

INTERSECTION_ID = "tram/PaperD-Intersection-v0"
OVERTAKE_ID = "tram/PaperD-Overtake-v0"
_ENTRY = ("tram.sim.paper_d.env:IntersectionEnv", "tram.sim.paper_d.vector_env:IntersectionVecEnv")

PLUGIN = Plugin(
    name="paperD",
    description="Paper D: crossing with hidden intentions; QPF, QID, QMDP, QMDP-IE, Oracle DQN",
    env_modules=("tram.sim.paper_d.kind",),
    agent_modules=("tram.agents.paper_d.kinds",),
    report_modules=("tram.report.paper_d.reports",),
    gym_ids=(
        GymId(INTERSECTION_ID, *_ENTRY),
        GymId(OVERTAKE_ID, *_ENTRY, kwargs={"params": {"overtake": True}}),
    ),
    rng_blocks=(0, 1),  # the simulator's draws (tags 1-10), the particle filter's (16-22)
)
