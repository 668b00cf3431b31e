"""Paper E: Model Transfer RL (MLEMTRL) on task families Chain, CartPole and dm_control's LQR."""

from tram.contract.plugins import Plugin

PLUGIN = Plugin(
    name="paperE",
    description="Paper E: model-transfer RL (MLEMTRL, Meta-MLEMTRL, PSRL) on Chain, CartPole, LQR",
    env_modules=("tram.sim.paper_e.kind",),
    agent_modules=("tram.agents.paper_e.kinds",),
    report_modules=("tram.report.paper_e.reports",),
    packages=("cvxpy", "clarabel", "scipy"),
    rng_blocks=(3,),  # tags 48-51
)
