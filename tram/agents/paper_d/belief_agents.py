"""Belief-state agents of Paper D (section 3.3, Table 1): QPF, QID, QMDP and QMDP-IE.

Every agent consumes the noisy observation (D.12), keeps one joint particle filter per
environment (Algorithms 3-4, `tram.belief`) and acts greedily on a Q(b, .) computed from it:

    QPF      Q of a DQN over the whole particle set, depth Z = M, mean over depth (Fig. 3)
    QID      Q of a DQN over [o, zeta^ID], the intention marginal (D.19, Fig. 4)
    QMDP     sum_m w_m Q_MDP(b_m, .) with the Oracle DQN's weights on every particle (D.20)
    QMDP-IE  Q_MDP([o, zeta^IE]) with the thresholded marginal (D.21, Fig. 4)

QPF and QID are trained with the filter in the loop (`tram.agents.paper_d.belief_env.BeliefVecEnv` through the
DQN trainer); QMDP and QMDP-IE evaluate the Oracle DQN's checkpoint and train nothing.

Agents also score their intention estimate against the simulator's ground truth
(info["intention"], used for nothing else) and expose it as `metrics()` rows
(seconds since first observation, name, value).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tram.agents.checkpoint import load_checkpoint
from tram.agents.dqn.agent import CHECKPOINT_FORMAT, DQNAgent
from tram.agents.dqn.config import DQNConfig
from tram.agents.paper_d.qpf_network import ParticleScaler, build_particle_network
from tram.belief.metrics import IntentionScorer
from tram.belief.observations import estimate_observation, particle_observations, qpf_observation
from tram.belief.params import FilterParams
from tram.belief.particle_filter import BeliefState, ParticleFilter, episode_of
from tram.sim.layout import ObservationLayout, split_observation
from tram.sim.paper_d.observation import layout_for_mode

TAKE_WAY, YIELD = 0, 1
DEFAULT_ZETA_THRESHOLD = 0.8  # Table 2

#: FilterParams fields a belief agent's params may set; the physical constants come from the
#: scenario (FilterParams.from_env), so they are not agent params.
FILTER_KEYS = (
    "n_particles",
    "resample_threshold",
    "sigma_a",
    "xi",
    "carry_weights",
    "resample_on_new_car",
    "car_params",
)


class BeliefAgent:
    """Shared machinery: the filter, its update in `act`, the intention score. Subclasses
    implement `q_from_belief(ego, cars, state)` -> (E, A)."""

    observation = "observed"

    def __init__(
        self,
        name: str,
        layout: ObservationLayout,
        filter_params: FilterParams | None = None,
        seed: int = 0,
        score: bool = True,
    ):
        self.name = name
        self.layout = layout
        self.filter_params = filter_params or FilterParams()
        self.seed = int(seed)
        self.filter: ParticleFilter | None = None
        self.scorer = IntentionScorer(self.filter_params.dt_decision) if score else None

    def _ensure(self, num_envs: int) -> ParticleFilter:
        if self.filter is None or self.filter.num_envs != num_envs:
            self.filter = ParticleFilter(
                self.filter_params, num_envs, self.layout.n_cars, seed=self.seed
            )
        return self.filter

    def reset(self, new_episode: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Forget the cars of the slots that start a new episode (their first observation is
        the next `act`'s, where Algorithm 3 initialises them).

        The filter's random numbers are keyed by (agent seed, episode index from
        info["next_episode_index"] / info["episode_index"], decision step, particle, car), so an
        episode's belief and actions do not depend on the batch size or slot that ran it."""
        new_episode = np.asarray(new_episode, bool)
        self._ensure(new_episode.size).reset(new_episode, episode=episode_of(info))

    def update_belief(self, obs: np.ndarray, info: dict[str, Any]):
        """Algorithm 4 with this step's observation; returns (ego, cars)."""
        obs = np.asarray(obs)
        pf = self._ensure(obs.shape[0])
        ego, cars = split_observation(obs, self.layout)
        pf.update(cars[..., :2], info["car_id"], info["car_mask"], ego, episode=episode_of(info))
        if self.scorer is not None and "intention" in info:
            self.scorer.add(pf.marginal(), info["intention"], pf.state.age, pf.state.present)
        return ego, cars

    def q_from_belief(
        self, ego: np.ndarray, cars: np.ndarray, state: BeliefState
    ) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Update the belief with `obs` (call once per environment step), then argmax_a Q(b, a)."""
        ego, cars = self.update_belief(obs, info)
        return self.q_from_belief(ego, cars, self.filter.state).argmax(-1).astype(np.int64)

    def metrics(self) -> list[tuple[int, str, float]]:
        """Intention-estimate quality per age bin: (seconds since first observation, name, value)."""
        return self.scorer.rows() if self.scorer is not None else []


class QMDPAgent(BeliefAgent):
    """QMDP (D.5, D.20): the Oracle DQN on every particle's state, Q averaged with the particle
    weights (= the 1/M mean of D.20 after resampling)."""

    def __init__(
        self,
        oracle: DQNAgent,
        layout: ObservationLayout,
        filter_params: FilterParams | None = None,
        seed: int = 0,
        score: bool = True,
    ):
        super().__init__("qmdp", layout, filter_params, seed, score)
        self.oracle = oracle

    def q_from_belief(self, ego, cars, state: BeliefState) -> np.ndarray:
        x = particle_observations(ego, state)  # (E, M, D)
        E, M, D = x.shape
        q = self.oracle.q_values(x.reshape(E * M, D)).reshape(E, M, -1)
        return np.einsum("em,ema->ea", np.exp(state.logw), q)


class QMDPIEAgent(BeliefAgent):
    """QMDP-IE (D.21): the Oracle DQN on [o, one-hot intention], yield iff P(yield) > threshold."""

    def __init__(
        self,
        oracle: DQNAgent,
        layout: ObservationLayout,
        zeta_threshold: float = DEFAULT_ZETA_THRESHOLD,
        filter_params: FilterParams | None = None,
        seed: int = 0,
        score: bool = True,
    ):
        super().__init__(f"qmdp_ie(zeta={zeta_threshold:g})", layout, filter_params, seed, score)
        if not 0.0 <= zeta_threshold <= 1.0:
            raise ValueError(f"zeta_threshold must be in [0, 1], got {zeta_threshold}")
        self.oracle = oracle
        self.zeta_threshold = float(zeta_threshold)

    def q_from_belief(self, ego, cars, state: BeliefState) -> np.ndarray:
        from tram.belief.particle_filter import intention_marginal

        return self.oracle.q_values(
            estimate_observation(ego, cars, intention_marginal(state), self.zeta_threshold)
        )


class QIDAgent(BeliefAgent):
    """QID (D.19): a DQN trained on [o, intention marginal] with the filter in the loop."""

    def __init__(
        self,
        dqn: DQNAgent,
        layout: ObservationLayout,
        filter_params: FilterParams | None = None,
        seed: int = 0,
        score: bool = True,
    ):
        super().__init__("qid", layout, filter_params, seed, score)
        self.dqn = dqn

    def q_from_belief(self, ego, cars, state: BeliefState) -> np.ndarray:
        from tram.belief.particle_filter import intention_marginal

        return self.dqn.q_values(estimate_observation(ego, cars, intention_marginal(state)))


class QPFAgent(BeliefAgent):
    """QPF (Fig. 3): a DQN over the whole particle set (depth Z = M) with a depth-mean layer."""

    def __init__(
        self,
        dqn: DQNAgent,
        layout: ObservationLayout,
        filter_params: FilterParams | None = None,
        seed: int = 0,
        score: bool = True,
    ):
        super().__init__("qpf", layout, filter_params, seed, score)
        self.dqn = dqn

    def q_from_belief(self, ego, cars, state: BeliefState) -> np.ndarray:
        return self.dqn.q_values(qpf_observation(ego, state))


# --- checkpoints ----------------------------------------------------------------------------


def load_qpf_dqn(path: str | Path, device: str = "cpu") -> DQNAgent:
    """A QPF checkpoint (written by DQNAgent.save during training) as a DQNAgent whose network
    is a ParticleSetNet and whose scaler is a ParticleScaler."""
    ckpt = load_checkpoint(path, device)
    if ckpt.get("format") != CHECKPOINT_FORMAT or ckpt.get("scaler", {}).get("kind") != "particles":
        raise ValueError(
            f"{path}: not a QPF ({CHECKPOINT_FORMAT} with a particle scaler) checkpoint"
        )
    config = DQNConfig.from_dict({**ckpt["config"], "device": device})
    lay = ckpt["layout"]
    scaler = ParticleScaler.from_dict(ckpt["scaler"])
    net = build_particle_network(
        config,
        lay["ego_dim"],
        lay["car_features"],
        lay["n_cars"],
        lay["n_actions"],
        scaler.n_particles,
    )
    net.load_state_dict(ckpt["state_dict"])
    net.eval()
    return DQNAgent(net.to(device), config, ckpt["observation"], ckpt["name"], scaler=scaler)


# --- agent kinds for the registry -------------------------------------------------------------


def _filter_params(params: dict, env_params: Any = None) -> FilterParams:
    return FilterParams.from_env(env_params, **{k: params[k] for k in FILTER_KEYS if k in params})


def _resolver(trainable: bool):
    defaults = {k: FilterParams().to_dict()[k] for k in FILTER_KEYS}
    defaults["seed"] = (
        0  # seed of the filter's counter-based noise (with the episode index) in evaluation
    )

    def resolve(params: dict, train: dict) -> tuple[dict, dict]:
        params, train = dict(params or {}), dict(train or {})
        for key in params:
            if key not in defaults:
                raise ValueError(f"unknown param '{key}' (valid: {', '.join(defaults)})")
        merged = {**defaults, **params}
        FilterParams.from_dict({k: merged[k] for k in FILTER_KEYS})  # validates values
        if not trainable:
            if train:
                raise ValueError(
                    "qmdp / qmdp_ie evaluate the Oracle DQN's weights and take no 'train' table"
                )
            return merged, {}
        return merged, DQNConfig.from_dict(train).to_dict()

    return resolve


def _layout_of(layout: Any, env=None, env_params: dict | None = None) -> ObservationLayout:
    if layout is not None and getattr(layout, "car_features", None) == 2:
        return layout
    if env is not None:
        return env.layout(env_params or {}, "observed")
    return layout_for_mode("observed", getattr(layout, "n_cars", 4))


def _load_oracle(checkpoint) -> DQNAgent:
    if checkpoint is None:
        raise ValueError("qmdp / qmdp_ie need the Oracle DQN's checkpoint")
    oracle = DQNAgent.load(checkpoint)
    if oracle.observation != "oracle" or oracle.network.car_features != 4:
        raise ValueError(f"{checkpoint}: not an Oracle DQN checkpoint (observation='oracle')")
    return oracle


def _build(kind: str):
    def build(
        params: dict,
        layout,
        checkpoint=None,
        thresholds=None,
        *,
        env=None,
        env_params=None,
        episode_seed=None,
    ):
        fp = _filter_params(params, env_params)
        lay = _layout_of(layout, env, env_params)
        seed = int(params.get("seed", 0))
        if episode_seed is not None:
            # The filter's counter RNG is keyed by (seed, episode index): mixing in the run's
            # episode seed gives every evaluation seed its own filter noise.
            seed = (int(episode_seed) << 20) ^ seed
        if kind == "qmdp":
            return QMDPAgent(_load_oracle(checkpoint), lay, fp, seed)
        if kind == "qmdp_ie":
            z = (thresholds or {}).get("zeta_threshold", DEFAULT_ZETA_THRESHOLD)
            return QMDPIEAgent(_load_oracle(checkpoint), lay, float(z), fp, seed)
        if checkpoint is None:
            raise ValueError(f"a {kind} agent needs a trained checkpoint")
        if kind == "qid":
            return QIDAgent(DQNAgent.load(checkpoint), lay, fp, seed)
        return QPFAgent(load_qpf_dqn(checkpoint), lay, fp, seed)

    return build


def train_belief_dqn(
    kind: str,
    params: dict,
    train: dict,
    *,
    env,
    env_params: dict,
    seed: int,
    total_env_steps: int,
    checkpoint_path: Path,
    on_progress=None,
):
    """Train QID or QPF: the DQN trainer on `BeliefVecEnv` (the filter in the loop, Alg. 5 l. 13)
    over the scenario's resolved params; `env` (the Paper D env kind) gives the outcomes."""
    from tram.agents.dqn.train import train as train_dqn
    from tram.agents.paper_d.belief_env import BeliefVecEnv
    from tram.contract.agents import TrainOutput

    fp = _filter_params(params, env_params)
    mode = kind

    def factory(num_envs: int, env_seed: int, observation: str):
        return BeliefVecEnv(env_params, num_envs, env_seed, mode=mode, filter_params=fp)

    result = train_dqn(
        DQNConfig.from_dict(train),
        env,
        env_params,
        seed=seed,
        observation="observed",
        total_env_steps=total_env_steps,
        checkpoint_path=checkpoint_path,
        on_progress=on_progress,
        env_factory=factory,
    )
    return TrainOutput(
        checkpoint=Path(checkpoint_path),
        metrics=list(result.metrics),
        wall_time_s=result.wall_time_s,
        env_steps=result.env_steps,
        grad_steps=result.grad_steps,
        summary={"stage_seconds": dict(result.timing), "episodes": result.episodes},
    )


def _train(kind: str):
    def train(params: dict, train: dict, **kw):
        return train_belief_dqn(kind, params, train, **kw)

    return train
