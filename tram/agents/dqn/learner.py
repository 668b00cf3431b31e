"""Double deep Q-learning (Paper D, Algorithm 5 and eq. D.22; van Hasselt et al. 2016).

    y = r + gamma * (1 - terminated) * Q(s', argmax_a' Q(s', a'; theta); theta^-)     (double)
    y = r + gamma * (1 - terminated) * max_a' Q(s', a'; theta^-)                     (eq. D.6)
    J(theta) = mean (y - Q(s, a; theta))^2     or the Huber loss of Paper C

The target network theta^- is a hard copy of theta every `target_update` gradient steps.
A network with a member axis (K stacked networks, `tram.agents.grouped`) is learned the same
way: batches are (K, B, ..), each member's loss is its own mean over its own B samples, the
losses are summed (so member k's gradient is its own), gradient norms are clipped per member,
and Adam, being elementwise, is K independent Adams in one fused call.
Q-masking (Paper B, eq. B.15): unavailable actions get -inf before every argmax / max, in acting
and in the target. Truncated (timed-out) transitions are stored with terminated = 0, so they
bootstrap; only true terminal states cut the return.
Speed (issue 10, docs/results/throughput.md): Adam runs as `FlatAdam` (one fused kernel over
flat buffers), and a network with `manual_backward` (the Fig. 2 CarSetNet) gets its gradient
by hand from `forward_cached` / `backward_cached` instead of autograd: the same numbers, 2x
the step rate at batch 128.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from tram.agents.dqn.config import DQNConfig
from tram.agents.dqn.flat_adam import FlatAdam
from tram.agents.dqn.network import members_of
from tram.agents.dqn.replay import ReplayBatch


def masked_argmax(q: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """argmax over the last axis among available actions (`mask` True = available)."""
    if mask is None:
        return q.argmax(-1)
    return q.masked_fill(~mask, float("-inf")).argmax(-1)


@torch.no_grad()
def td_targets(
    online: nn.Module,
    target: nn.Module,
    next_obs: torch.Tensor,
    reward: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    double: bool = True,
    next_mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """Bootstrapped targets y of eq. D.22 (double) or eq. D.6 (double=False), shape (B,)."""
    q_next_target = target(next_obs)
    if double:
        was_training = online.training
        if was_training:
            online.eval()  # the action choice of the target does not see dropout noise
        a_star = masked_argmax(online(next_obs), next_mask)
        if was_training:
            online.train()
    else:
        a_star = masked_argmax(q_next_target, next_mask)
    q_next = q_next_target.gather(-1, a_star.unsqueeze(-1)).squeeze(-1)
    return reward + gamma * (1.0 - terminated) * q_next


def epsilon_greedy(
    q: np.ndarray, epsilon: float, rng: np.random.Generator, action_mask: np.ndarray | None = None
) -> np.ndarray:
    """argmax_a q (E, A), or with probability epsilon a uniform available action (Alg. 5 l. 7-11)."""
    if action_mask is not None:
        q = np.where(action_mask, q, -np.inf)
    actions = q.argmax(-1).astype(np.int64)
    if epsilon > 0:
        explore = rng.random(len(actions)) < epsilon
        if explore.any():
            scores = rng.random(q.shape)
            if action_mask is not None:
                scores = np.where(action_mask, scores, -1.0)
            actions[explore] = scores[explore].argmax(-1)
    return actions


@torch.no_grad()
def clip_grad_norm_per_member_(params: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """`nn.utils.clip_grad_norm_` for each member of stacked parameters (K, ..) separately.

    Member k's gradient is scaled by min(1, max_norm / (||g_k|| + 1e-6)), as torch scales a
    single network's; returns the K norms before clipping.
    """
    grads = [p.grad for p in params if p.grad is not None]
    norms = torch.stack([g.flatten(1).square().sum(1) for g in grads]).sum(0).sqrt()
    coef = (max_norm / (norms + 1e-6)).clamp_max(1.0)
    for g in grads:
        g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))
    return norms


class DQNLearner:
    """Owns the online / target networks and the optimiser; `update` is one gradient step.

    `members` is K when the network has a member axis (then every batch array has a leading
    K), None for a single network. Parameters with requires_grad=False (a fixed prior) are
    left out of the optimiser.
    """

    def __init__(self, config: DQNConfig, network: nn.Module):
        self.config = config
        self.device = torch.device(config.device)
        self.online = network.to(self.device)
        self.members = members_of(self.online)
        self.target = copy.deepcopy(self.online)
        self.target.eval()
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.params = [p for p in self.online.parameters() if p.requires_grad]
        if self.device.type in ("cpu", "cuda"):
            # torch's fused Adam kernel once over flat buffers (the same numbers; see flat_adam)
            self.optimizer: torch.optim.Adam = FlatAdam(self.params, lr=config.learning_rate)
        else:
            self.optimizer = torch.optim.Adam(self.params, lr=config.learning_rate)
        # dropout makes the online network stochastic: then Q(s', .) for the argmax is taken in eval mode
        # dropout as a module (nn.Dropout) or as the Fig. 2 MLP's functional F.dropout: either
        # way acting and the double-DQN argmax must run in eval mode, without the noise
        self._stochastic = any(
            (isinstance(m, nn.Dropout) and m.p > 0) or float(getattr(m, "dropout", 0.0) or 0.0) > 0
            for m in self.online.modules()
        )
        self.grad_steps = 0
        # one online pass over [s; s'] saves per-op overhead on small networks; an arithmetic-bound
        # network (QPF's particle set) sets concat_double_forward = False to skip the s' backward
        self._concat = bool(getattr(network, "concat_double_forward", True))
        # the Fig. 2 network's gradient by hand (CarSetNet.backward_cached): the same function as
        # autograd's with a third of the ops; False forces autograd (tests compare the two)
        self.manual_backward = bool(getattr(network, "manual_backward", False))

    def sync_target(self) -> None:
        """theta^- <- theta (Algorithm 5 line 18)."""
        self.target.load_state_dict(self.online.state_dict())

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Greedy-mode Q(obs, .) of the online network as numpy, (E, A)."""
        if self._stochastic:
            self.online.eval()
        q = self.online(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        if self._stochastic:
            self.online.train()
        return q.cpu().numpy()

    def act(
        self,
        obs: np.ndarray,
        epsilon: float,
        rng: np.random.Generator | Sequence[np.random.Generator],
        action_mask: np.ndarray | None = None,
    ) -> np.ndarray:
        """Epsilon-greedy actions (E,) int64; random actions are drawn among available ones.

        With a member axis obs is (K, E, D) and `rng` holds one generator per member: member k's
        exploration draws come from its own stream, as in a run of its own; actions (K, E).
        """
        q = self.q_values(obs)
        mask = action_mask if self.config.q_masking else None
        if self.members is None:
            return epsilon_greedy(q, epsilon, rng, mask)
        return np.stack(
            [
                epsilon_greedy(q[k], epsilon, rng[k], None if mask is None else mask[k])
                for k in range(self.members)
            ]
        )  # numpy draws only: one stream per member

    def update(self, batch: ReplayBatch) -> float | np.ndarray:
        """One gradient step on a mini-batch (Algorithm 5 line 16); returns the loss.

        With a member axis the batch arrays are (K, B, ..) and the K losses come back as (K,).
        """
        cfg, dev = self.config, self.device
        obs = torch.from_numpy(batch.obs).to(dev)
        next_obs = torch.from_numpy(batch.next_obs).to(dev)
        action = torch.from_numpy(batch.action).to(dev)
        reward = torch.from_numpy(batch.reward).to(dev)
        terminated = torch.from_numpy(batch.terminated).to(dev)
        next_mask = None
        if cfg.q_masking and batch.next_mask is not None:
            next_mask = torch.from_numpy(batch.next_mask).to(dev)
        if self.manual_backward:
            return self._update_by_hand(obs, next_obs, action, reward, terminated, next_mask)
        if cfg.double and not self._stochastic and self._concat:
            # Same targets as td_targets(), with the online network run once on [s; s'] (speed).
            n = obs.shape[-2]  # the batch axis: (B, D) or (K, B, D)
            q_both = self.online(torch.cat([obs, next_obs], dim=-2))
            q_all, q_next_online = q_both[..., :n, :], q_both[..., n:, :].detach()
            with torch.no_grad():
                q_next = self.target(next_obs).gather(
                    -1, masked_argmax(q_next_online, next_mask).unsqueeze(-1)
                )
                y = reward + cfg.gamma * (1.0 - terminated) * q_next.squeeze(-1)
        else:
            y = td_targets(
                self.online,
                self.target,
                next_obs,
                reward,
                terminated,
                cfg.gamma,
                cfg.double,
                next_mask,
            )
            q_all = self.online(obs)
        q = q_all.gather(-1, action.unsqueeze(-1)).squeeze(-1)
        if self.members is None:
            loss = F.huber_loss(q, y, delta=cfg.huber_delta) if cfg.huber else F.mse_loss(q, y)
        else:  # each member's mean over its own samples; the sum keeps member gradients apart
            if cfg.huber:
                each = F.huber_loss(q, y, reduction="none", delta=cfg.huber_delta)
            else:
                each = (q - y).square()
            member_loss = each.mean(-1)
            loss = member_loss.sum()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self._apply_gradients()
        if self.members is None:
            return float(loss.detach())
        return member_loss.detach().cpu().numpy()

    def _apply_gradients(self) -> None:
        """Clip (per member in a group), step the optimiser, count the step and copy the
        target network every `target_update` steps: the end of both update paths."""
        cfg = self.config
        if cfg.max_grad_norm > 0:
            if self.members is None:
                nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
            else:
                clip_grad_norm_per_member_(self.params, cfg.max_grad_norm)
        self.optimizer.step()
        self.grad_steps += 1
        if self.grad_steps % cfg.target_update == 0:
            self.sync_target()

    @torch.no_grad()
    def _update_by_hand(self, obs, next_obs, action, reward, terminated, next_mask):
        """`update` for a network with `manual_backward`: forward with cached activations, the
        loss gradient dL/dQ(s, a) written out, then `backward_cached` (no autograd graph)."""
        cfg = self.config
        n = obs.shape[-2]
        if cfg.double:  # one online pass over [s; s'], as in the autograd path
            q_both, cache = self.online.forward_cached(torch.cat([obs, next_obs], dim=-2))
            q_all, q_choose = q_both[..., :n, :], q_both[..., n:, :]
            q_target = self.target.forward_cached(next_obs)[0]
        else:
            q_all, cache = self.online.forward_cached(obs)
            q_target = q_choose = self.target.forward_cached(next_obs)[0]
        a_star = masked_argmax(q_choose, next_mask).unsqueeze(-1)
        y = reward + cfg.gamma * (1.0 - terminated) * q_target.gather(-1, a_star).squeeze(-1)
        act = action.unsqueeze(-1)
        d = q_all.gather(-1, act).squeeze(-1) - y
        if cfg.huber:  # d/dq of the mean Huber loss: the clipped error over B
            each = F.huber_loss(d, torch.zeros_like(d), reduction="none", delta=cfg.huber_delta)
            g = d.clamp(-cfg.huber_delta, cfg.huber_delta).mul_(1.0 / n)
        else:  # d/dq of the mean squared error: 2 (q - y) / B
            each = d.square()
            g = d * (2.0 / n)
        member_loss = each.mean(-1)
        dq = torch.zeros_like(q_all).scatter_(-1, act, g.unsqueeze(-1))  # dL/dQ(s, .)
        self.online.backward_cached(cache, dq)
        self._apply_gradients()
        if self.members is None:
            return float(member_loss)
        return member_loss.cpu().numpy()
