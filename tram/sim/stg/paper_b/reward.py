"""The reward of Paper B §5.4 and its comfort and crash terms (numpy, (E,) arrays).

    r_t = 1 on success, -1 on failure (a collision), 0.5 on timeout (tau >= tau_m), and on
    every other decision f(p_crash, p_comf), eq. B.18:

        f = alpha p_crash tau_m / (tau - t_pred) + beta p_comf tau_m / tau,  alpha + beta = 1.

How B.18 is read here (docs/assumptions.md, "Paper B"): both terms are costs, so f enters
with a minus sign (§5.4: the timeout reward 0.5 was set "higher than the average accumulated
reward from p_comf, so that the total accumulated reward would be positive in case of
timeouts": the comfort reward is negative). The printed ratios are rates per unit of tau_m;
one decision of dtau s gets dtau / tau_m of them, so

        f = -(alpha p_crash dtau / (tau - t_pred) + beta p_comf dtau / tau),

with tau the episode time at the end of the decision (>= dtau > 0) and t_pred the time the
episode's first crash prediction was made (the start of the first decision whose plan was
infeasible; §5.4: "t_pred is set to the first time a crash prediction is triggered"), so the
crash term is alpha at that decision, alpha / 2 at the next, ... and each factor is in
(0, 1]: finite where the printed tau_m / (tau - t_pred) is not (at tau = t_pred).
"""

from __future__ import annotations

import numpy as np

from tram.control.mpc import MPCParams, p_comf


def b18(
    p_crash: np.ndarray,
    p_comfort: np.ndarray,
    tau: np.ndarray,
    t_pred: np.ndarray,
    dtau: float,
    alpha: float,
) -> np.ndarray:
    """f(p_crash, p_comf) of eq. B.18 per decision, read as above: -(alpha p_crash dtau /
    (tau - t_pred) + (1 - alpha) p_comf dtau / tau). tau (E,) s at the decision's end; t_pred
    (E,) s (nan where no crash prediction yet: then p_crash must be 0)."""
    since = np.where(np.isnan(t_pred), dtau, tau - t_pred)
    crash = np.where(p_crash > 0, p_crash * dtau / np.maximum(since, dtau), 0.0)
    comfort = p_comfort * dtau / np.maximum(tau, dtau)
    return -(alpha * crash + (1.0 - alpha) * comfort)


def decision_reward(
    success: np.ndarray,
    collision: np.ndarray,
    timeout: np.ndarray,
    f: np.ndarray,
    r_success: float,
    r_collision: float,
    r_timeout: float,
) -> np.ndarray:
    """r_t of §5.4: the terminal rewards where an episode ended, else B.18's f."""
    return np.select([success, collision, timeout], [r_success, r_collision, r_timeout], f)


def realised_comfort(a_path: np.ndarray, dt: float, mpc: MPCParams) -> np.ndarray:
    """p_comf of §5.4 for what a controller without a plan did (the sliding-mode ego): the
    same sum over the accelerations a_path (E, K + 1) at the physics steps of one decision
    and the jerks between them, normalised by sigma for K steps (MPCParams' comfort weights
    and jerk scale), clipped to [0, 1]."""
    k = a_path.shape[1] - 1
    j = np.diff(a_path, axis=1) / dt
    return p_comf(a_path, j, _with_horizon(mpc, k))


def _with_horizon(mpc: MPCParams, k: int) -> MPCParams:
    if k == mpc.horizon:
        return mpc
    return MPCParams.from_dict({**mpc.to_dict(), "horizon": max(k, 2)})
