"""Diagnostic (docs/results/README.md): the Oracle DQN of each seed of a database's
`paperD-4cars` evaluations, on its own evaluation episodes, fed

- `true`: the true state (its Table 3 row);
- `all_tw`: the true positions and speeds with every car's intention set to take way;
- `all_tw_noisy`: `all_tw` plus the observation noise of D.13-D.14 (sigma_p = 2 m, sigma_v =
  1 m/s, one fixed-seed draw per decision).

`all_tw_noisy` is what QMDP-IE at a high zeta_threshold sees when the filter adds nothing:
how much of its collisions the Oracle's network alone explains.

    python tools/oracle_without_intentions.py /tmp/q/quick.db /tmp/q/checkpoints
"""

from __future__ import annotations

import json
import sqlite3
import sys
from collections import Counter

import numpy as np

from tram.contract.agents import agent_kinds
from tram.contract.envs import env_kinds
from tram.contract.rollout import evaluate

MODES = ("true", "all_tw", "all_tw_noisy")
EGO_FEATURES, CAR_FEATURES = 4, 4  # the oracle observation: ego, then [p, v, tw, yd] per car


class Masked:
    """An agent whose oracle observation is edited before it acts."""

    def __init__(self, agent, mode: str, seed: int = 0) -> None:
        self.agent, self.mode = agent, mode
        self.rng = np.random.default_rng(seed)

    def __getattr__(self, name):
        return getattr(self.agent, name)

    def act(self, obs, info):
        o = np.array(obs, copy=True)
        cars = o[:, EGO_FEATURES:].reshape(o.shape[0], -1, CAR_FEATURES)
        here = cars[..., 0] != -1  # absent slots hold -1
        if self.mode != "true":
            cars[..., 2] = np.where(here, 1.0, cars[..., 2])
            cars[..., 3] = np.where(here, 0.0, cars[..., 3])
        if self.mode == "all_tw_noisy":
            noise_p = 2.0 * self.rng.standard_normal(here.shape)
            noise_v = 1.0 * self.rng.standard_normal(here.shape)
            cars[..., 0] = np.where(here, cars[..., 0] + noise_p, cars[..., 0])
            cars[..., 1] = np.where(here, np.maximum(cars[..., 1] + noise_v, 0.0), cars[..., 1])
        o[:, EGO_FEATURES:] = cars.reshape(o.shape[0], -1)
        return self.agent.act(o, info)


def main(db: str, checkpoints: str, episodes: int = 500) -> None:
    rows = sqlite3.connect(db).execute(
        "select config from runs where kind = 'eval' and agent = 'oracle-dqn' "
        "and scenario = 'paperD-4cars' and status = 'done'"
    )
    for (text,) in rows.fetchall():
        cfg = json.loads(text)
        agent_cfg, env = cfg["agent"], cfg["env"]
        kind, env_kind = agent_kinds()[agent_cfg["kind"]], env_kinds()[env["kind"]]
        observation = kind.observation(agent_cfg["params"])
        layout = env_kind.layout(env["params"], observation)
        seed = cfg["episode_seed"]

        def make(n, params=env["params"], s=seed, ob=observation, ek=env_kind):
            return ek.make_vec(params, n, s, ob)

        for mode in MODES:
            agent = kind.build(
                agent_cfg["params"],
                layout,
                f"{checkpoints}/{cfg['weights']}.pt",
                {},
                env=env_kind,
                env_params=env["params"],
                episode_seed=seed,
            )
            res = evaluate(Masked(agent, mode), make, n_episodes=episodes, batch_size=250)
            shares = Counter(env_kind.outcomes.label(res.outcome))
            pct = {k: round(100 * v / episodes, 1) for k, v in sorted(shares.items())}
            print(cfg["seed"], mode, pct, flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
