"""The DRQN learner (§5.4): double deep Q-learning on sequences, the loss on the last step.

For a window o_1..o_L of one episode (`tram.agents.paper_a.replay`) and its last transition
(a_L, r_L, o'_L, terminated):

    Q(o_L, .)   online LSTM over o_1..o_L from a zero state (reset where the episode starts)
    y           r_L + gamma (1 - terminated) Q(o'_L, argmax_a Q(o'_L, a; theta); theta^-)
                with Q(o'_L, .) after the same L steps (online for the argmax, target for
                the value); double=False: the target network's max (eq. A.7)
    J(theta)    mean (y - Q(o_L, a_L))^2 (or Huber): the first L - 1 steps only warm up

Q-masking takes the mask of o'_L in the target's argmax, as `DQNLearner` does. Everything else
is `tram.agents.dqn.learner.DQNLearner`'s: target copies, gradient clipping, FlatAdam, seed
groups over a member axis (batches (K, B, ..), each member's mean loss, summed).

Acting carries the LSTM state of every environment of the batch (`q_values` steps it once per
decision); `episodes_done(done)` zeroes it where an episode ended (the next obs starts one).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from tram.agents.dqn.learner import DQNLearner, masked_argmax
from tram.agents.paper_a.network import align_windows
from tram.agents.paper_a.replay import SequenceBatch


class DRQNLearner(DQNLearner):
    """`DQNLearner` for a `RecurrentPaperANet`: sequence updates and stateful acting."""

    def __init__(self, config, network):
        super().__init__(config, network)
        self.state = None  # the acting LSTM state (h, c), (.., E, H); None: every slot at zero

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) of one decision step of every environment, carrying their states."""
        if self._stochastic:
            self.online.eval()
        x = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        q, self.state = self.online.step(x, self.state)
        if self._stochastic:
            self.online.train()
        return q.cpu().numpy()

    def episodes_done(self, done: np.ndarray) -> None:
        """Zero the acting state of the environments whose episode ended, (E,) or (K, E)."""
        if self.state is None or not np.any(done):
            return
        keep = torch.as_tensor(~np.asarray(done, bool), device=self.device).unsqueeze(-1)
        self.state = tuple(s * keep for s in self.state)

    def update(self, batch: SequenceBatch) -> float | np.ndarray:
        """One gradient step on `batch_size` windows; returns the loss ((K,) with members)."""
        cfg, dev = self.config, self.device
        # each window shifted to start at its last reset (align_windows): no mask in the LSTM
        obs, at = align_windows(
            torch.from_numpy(batch.obs).to(dev), torch.from_numpy(batch.reset).to(dev), 2
        )  # obs (.., B, L + 1, D); at (.., B, 2): the steps of o_L and o'_L
        action = torch.from_numpy(batch.action).to(dev)
        reward = torch.from_numpy(batch.reward).to(dev)
        terminated = torch.from_numpy(batch.terminated).to(dev)
        next_mask = None
        if cfg.q_masking and batch.next_mask is not None:
            next_mask = torch.from_numpy(batch.next_mask).to(dev)
        q_pair = self.online.q_at(obs, at)  # (.., B, 2, A): Q(o_L, .) and Q(o'_L, .)
        q = q_pair[..., 0, :].gather(-1, action.unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            q_target = self.target.q_at(obs, at[..., 1:])[..., 0, :]
            if not cfg.double:
                q_choose = q_target
            elif self._stochastic:  # the argmax without dropout noise, as DQNLearner takes it
                self.online.eval()
                q_choose = self.online.q_at(obs, at[..., 1:])[..., 0, :]
                self.online.train()
            else:
                q_choose = q_pair[..., 1, :].detach()
            a_star = masked_argmax(q_choose, next_mask).unsqueeze(-1)
            y = reward + cfg.gamma * (1.0 - terminated) * q_target.gather(-1, a_star).squeeze(-1)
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
