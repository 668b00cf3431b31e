"""Paper B: the DRQN of Paper A deciding, the MPC planner of §4.1 (or the sliding-mode
controller of §4.2) driving, on the STG intersection's single and double crossings."""

from tram.contract.plugins import GymId, Plugin

STG_B_ID = "tram/PaperB-STG-v0"  # params: ego_controller ("mpc" | "sliding_mode"), crossings, ...

PLUGIN = Plugin(
    name="paperB",
    description="Paper B: DRQN decisions through an MPC planner (B.5) or a sliding-mode "
    "controller, Q-masking and the reward B.18",
    env_modules=("tram.sim.stg.paper_b.kind",),
    report_modules=("tram.report.paper_b.reports",),
    gym_ids=(
        GymId(
            STG_B_ID,
            "tram.sim.stg.paper_b.env:PaperBEnv",
            "tram.sim.stg.paper_b.vector_env:PaperBVecEnv",
        ),
    ),
    packages=("cvxpy", "clarabel", "numba"),
)
