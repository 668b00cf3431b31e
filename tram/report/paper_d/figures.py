"""The numbers and drawings of Paper D's own figures: Fig. 5 (outcomes against traffic
density) and Fig. 6 (one episode of a belief agent with the filter's intention bars). Fig. 8
is an outcome figure over a threshold axis (`tram.report.figures.threshold_frame`)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from sqlalchemy import select

from tram.report.figures import _record
from tram.report.tables import POINTS, build_outcome_table
from tram.store.db import Store
from tram.store.models import Run

DENSITY_SCENARIOS = {1: "paperD-1car", 2: "paperD-2cars", 3: "paperD-3cars", 4: "paperD-4cars"}


def density_frame(
    store: Store,
    agent: str,
    profile: str | None = None,
    scenarios: dict[int, str] | None = None,
    run_keys=None,
    profile_label: str | None = None,
) -> pd.DataFrame:
    """The numbers behind Paper D Fig. 5: outcome shares and success time per car count
    (only runs in `run_keys`, the plan's, where given; see build_outcome_table)."""
    recs = []
    for n_cars, scen in (scenarios or DENSITY_SCENARIOS).items():
        table = build_outcome_table(
            store,
            POINTS,
            scenario=scen,
            profile=profile_label if run_keys is not None else profile,
            agents=[agent],
            run_keys=run_keys,
        )
        recs += [_record("n_cars", n_cars, scen, row) for row in table.rows]
    return pd.DataFrame.from_records(recs)


def figure_episode(
    store: Store,
    agent: str,
    output: Path,
    episode: int = 0,
    scenario: str = "paperD-4cars",
    experiment: str = "paperD",
) -> Path:
    """Paper D Fig. 6: one evaluation episode of a belief agent, with its intention bars."""
    from tram.contract.agents import agent_kinds
    from tram.contract.envs import env_kinds
    from tram.errors import TramError
    from tram.report.paper_d.episode_strip import collect_episode, render_episode

    with store.session() as s:
        run = s.scalars(
            select(Run)
            .where(
                Run.agent == agent,
                Run.kind == "eval",
                Run.status == "done",
                Run.scenario == scenario,
            )
            .order_by(Run.ended_at.desc())
        ).first()
    if run is None:
        raise TramError(
            f"no finished evaluation of agent {agent!r} on {scenario!r}",
            f"run `tram sweep {experiment}` first, or pass --agent",
        )
    cfg = run.config
    kind = agent_kinds()[cfg["agent"]["kind"]]
    ck = store.checkpoint_file(cfg["weights"]) if cfg.get("weights") else None
    env = cfg["env"]
    layout = env_kinds()[env["kind"]].layout(
        env["params"], kind.observation(cfg["agent"]["params"])
    )
    policy = kind.build(
        cfg["agent"]["params"],
        layout,
        str(ck) if ck else None,
        cfg.get("thresholds", {}),
        env_params=env["params"],
        episode_seed=cfg["episode_seed"],
    )
    if not hasattr(policy, "filter"):
        raise TramError(
            f"agent {agent!r} keeps no particle filter to draw",
            "pick a belief agent: qmdp, qmdp-ie, qid or qpf",
        )
    from tram.sim.paper_d.params import IntersectionParams

    frames, _ = collect_episode(
        policy,
        IntersectionParams.from_dict(env["params"]),
        seed=cfg["episode_seed"],
        episode=episode,
    )
    return Path(render_episode(frames, output))
