"""Paper E: Model Transfer RL (MLEMTRL) on task families Chain, CartPole and dm_control's LQR."""

from tram.contract.plugins import Plugin

PLUGIN = Plugin(
    name="paperE",
    description="Paper E: MLEMTRL's task families (Chain, CartPole, LQR) as env kinds",
    env_modules=("tram.sim.paper_e.kind",),
    rng_blocks=(3,),  # tags 48-51
)
