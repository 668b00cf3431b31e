"""Paper A's Q-network (§6.3, Fig. 3), for any car-set observation (`ObservationLayout`).

    xi_i  = [ego features, features of car i]    (-1 where car i is absent)    (§6.3)
    h1_i  = tanh(W1 xi_i + b1)                    shared by every car           (A.9)
    h2_i  = tanh(W2 h1_i + b2)                    shared by every car           (A.10)
    h_ego = tanh(W1^ego xi_5 + b^ego)             xi_5: the ego branch's input  (A.11)
    h3    = tanh(W2^ego h_ego + sum_i W3i h2_i + b3)   one W3i per car slot     (A.12)
    h4_t  = LSTM(h3 | h4_{t-1})                   the recurrent variant only    (A.13)
    Q     = W_Q h4 + b_4                          (h3 without the LSTM)         (A.14)

A.12's sum over per-car weights is one affine layer over the concatenation [h_ego, h2_1, ...,
h2_N]: slot i keeps its own columns W3i (the "follow car i" action needs to know which car is
which), while W1 and W2 see every car alike. `car_ego_dim` says which ego features go into each
xi_i (Paper A: the ego's p, v, a, delta) and which into the ego branch (Paper A: the predicted
accelerations a^{e,A}_{t+1}); by default every ego feature goes into both. `shared=False` is the
fully connected ablation of Fig. 7: tanh layers over the whole observation with as many units
as the shared network's N copies of each car layer, then the joint layers.

Every parameter lives in a `tram.agents.dqn.network.Dense` layer (the LSTM's gates too), so
seed groups stack these networks like the Fig. 2 one (`tram.agents.dqn.members`); dropout
(§5.3) is `nn.Dropout` after every hidden tanh layer of the per-car, ego and fully connected
sub-networks (A.9-A.11; after h3 too with `dropout_joint`), which the DQN learner detects (its
argmax over Q(s', .) is then taken without dropout noise).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from tram.agents.dqn.network import Dense, QHead, affine

ABSENT = -1.0  # the papers' value of every feature of an absent car slot


class TanhStack(nn.Module):
    """Dense + tanh (+ dropout) layers over the last axis, any leading axes."""

    def __init__(self, in_dim: int, widths: Sequence[int], dropout: float = 0.0):
        super().__init__()
        self.layers = nn.ModuleList()
        for w in widths:
            self.layers.append(Dense(in_dim, int(w)))
            in_dim = int(w)
        self.out_dim = in_dim
        self.drop = nn.Dropout(dropout) if dropout > 0 else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = torch.tanh(affine(x, layer.weight, layer.bias))
            if self.drop is not None:
                x = self.drop(x)
        return x


class PaperANet(nn.Module):
    """Q(o) of eqs. A.9-A.12 and A.14 (no LSTM): `stg_dqn`'s network, (.., obs_dim) -> (.., A).

    `features(obs)` is h3 (A.12), the input of the LSTM in `RecurrentPaperANet`.
    """

    def __init__(
        self,
        ego_dim: int,
        car_features: int,
        n_cars: int,
        n_actions: int,
        *,
        car_hidden: Sequence[int] = (32, 32),
        ego_hidden: Sequence[int] = (16,),
        joint_hidden: Sequence[int] = (64,),
        shared: bool = True,
        car_ego_dim: int = -1,
        dropout: float = 0.0,
        dropout_joint: bool = False,
        dueling: bool = False,
    ):
        super().__init__()
        if n_cars < 1 or car_features < 1:
            raise ValueError(
                f"Paper A's network needs car slots, got n_cars={n_cars}, "
                f"car_features={car_features}"
            )
        if not -1 <= car_ego_dim < ego_dim or (car_ego_dim == -1 and ego_dim == 0):
            raise ValueError(
                f"car_ego_dim must be -1 or in [0, {ego_dim - 1}] for {ego_dim} ego features "
                f"(the rest feed the ego branch of eq. A.11), got {car_ego_dim}"
            )
        self.ego_dim, self.car_features, self.n_cars, self.n_actions = (
            int(ego_dim),
            int(car_features),
            int(n_cars),
            int(n_actions),
        )
        self.shared = bool(shared)
        self.car_ego_dim = int(car_ego_dim)
        if self.shared:
            n_ego_car = ego_dim if car_ego_dim == -1 else car_ego_dim
            self.car = TanhStack(n_ego_car + car_features, car_hidden, dropout)  # A.9-A.10
            self.ego = TanhStack(ego_dim - max(car_ego_dim, 0), ego_hidden, dropout)  # A.11
            joint_in = self.ego.out_dim + n_cars * self.car.out_dim
        else:  # Fig. 7's fully connected network: the car layers' units, over the whole o
            self.body = TanhStack(self.obs_dim, [n_cars * int(w) for w in car_hidden], dropout)
            joint_in = self.body.out_dim
        # A.12 (and any further layers); with dropout there too, next to the Q head, the DQN
        # stayed at the keep-speed rule's level (docs/results/paperA-quick.md): off unless
        # dropout_joint
        self.joint = TanhStack(joint_in, joint_hidden, dropout if dropout_joint else 0.0)
        self.out_dim = self.joint.out_dim
        self.head = self.make_head(self.out_dim, dueling)

    def make_head(self, in_dim: int, dueling: bool) -> QHead:
        return QHead(in_dim, self.n_actions, dueling)  # A.14

    @property
    def obs_dim(self) -> int:
        return self.ego_dim + self.n_cars * self.car_features

    def car_inputs(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(xi_1..xi_N (.., N, F'), xi_5 (.., D_ego')) of a flat observation (.., obs_dim)."""
        De, n = self.ego_dim, self.car_ego_dim
        ego = obs[..., :De]
        cars = obs[..., De : self.obs_dim].unflatten(-1, (self.n_cars, self.car_features))
        ego_car, ego_branch = (ego, ego) if n == -1 else (ego[..., :n], ego[..., n:])
        xi = torch.cat([ego_car.unsqueeze(-2).expand(*cars.shape[:-1], -1), cars], -1)
        absent = (cars == ABSENT).all(-1, keepdim=True)  # xi_i is -1 for an absent car (§6.3)
        return xi.masked_fill(absent, ABSENT), ego_branch

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """h3 of eq. A.12, (.., obs_dim) -> (.., out_dim)."""
        if not self.shared:
            return self.joint(self.body(obs))
        xi, xi_ego = self.car_inputs(obs)
        h2 = self.car(xi)  # (.., N, H2): the same W1, W2 for every car (A.9-A.10)
        return self.joint(torch.cat([self.ego(xi_ego), h2.flatten(-2)], -1))  # A.11-A.12

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(obs))


#: the LSTM's carried state (h, c), each (.., lstm_hidden)
State = tuple[torch.Tensor, torch.Tensor]


class LSTMLayer(nn.Module):
    """The LSTM of eq. A.13 (Hochreiter & Schmidhuber), its gates in two `Dense` layers.

    gates = x W_x + b_x + h W_h + b_h, split as torch orders them: input i, forget f (sigmoid),
    cell candidate g (tanh), output o (sigmoid); c' = f c + i g, h' = o tanh(c'). A sequence
    without resets runs torch's fused `torch.lstm` on these weights (one call per member of a
    seed group); one with resets, or a single step, the same cell written out.
    """

    def __init__(self, in_dim: int, hidden: int):
        super().__init__()
        self.hidden = int(hidden)
        self.x = Dense(in_dim, 4 * self.hidden)
        self.h = Dense(self.hidden, 4 * self.hidden)

    def zero_state(self, lead: Sequence[int], like: torch.Tensor) -> State:
        z = like.new_zeros(*lead, self.hidden)
        return z, z

    def cell(self, gx: torch.Tensor, state: State) -> State:
        """One step from the projected input gx = x W_x + b_x + b_h (.., 4H) and (h, c)."""
        h, c = state
        W, H4 = self.h.weight, 4 * self.hidden
        if W.dim() == 3:  # a group: member k's rows meet member k's weights (as `affine`)
            K = W.shape[0]
            g = torch.baddbmm(gx.reshape(K, -1, H4), h.reshape(K, -1, self.hidden), W)
        else:
            g = torch.addmm(gx.reshape(-1, H4), h.reshape(-1, self.hidden), W)
        g = g.view(gx.shape)
        ifg_o = g.split([2 * self.hidden, self.hidden, self.hidden], -1)
        i, f = torch.sigmoid(ifg_o[0]).chunk(2, -1)
        c = torch.addcmul(f * c, i, torch.tanh(ifg_o[1]))
        return torch.sigmoid(ifg_o[2]) * torch.tanh(c), c

    def project(self, x: torch.Tensor) -> torch.Tensor:
        """x W_x + b_x + b_h over the last axis: every step's input part of the gates."""
        return affine(x, self.x.weight, self.x.bias + self.h.bias)

    def forward(
        self, x: torch.Tensor, state: State | None = None, reset: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, State]:
        """Outputs (.., T, H) of a sequence x (.., T, in) from `state` (zero if None).

        `reset` (.., T) bool zeroes the state before step t where set (an episode starts
        there, or the steps before it are not the same episode's): the output at and after t
        does not depend on anything before t.
        """
        if reset is None:
            return self._fused(x, state)
        if state is None:
            state = self.zero_state(x.shape[:-2], x)
        keep = (~reset).to(x.dtype).unsqueeze(-1).unbind(-2)
        out = []
        for gx, k in zip(self.project(x).unbind(-2), keep, strict=True):
            state = self.cell(gx, (state[0] * k, state[1] * k))
            out.append(state[0])
        return torch.stack(out, -2), state

    def _fused(self, x: torch.Tensor, state: State | None) -> tuple[torch.Tensor, State]:
        """`forward` without resets by `torch.lstm` (batch first), member by member."""
        Wx, Wh, bx, bh = self.x.weight, self.h.weight, self.x.bias, self.h.bias
        group = Wx.dim() == 3
        members = [slice(None)] if not group else list(range(Wx.shape[0]))
        out, hs, cs = [], [], []
        for k in members:
            xk = x[k] if group else x
            lead = xk.shape[:-2]
            flat = xk.reshape(-1, *xk.shape[-2:])
            if state is None:
                h0 = c0 = flat.new_zeros(1, flat.shape[0], self.hidden)
            else:
                h0, c0 = (s[k].reshape(1, -1, self.hidden) for s in state)
            params = [Wx[k].t(), Wh[k].t(), bx[k], bh[k]]
            y, h, c = torch.lstm(flat, (h0, c0), params, True, 1, 0.0, self.training, False, True)
            out.append(y.view(*lead, *y.shape[-2:]))
            hs.append(h.view(*lead, self.hidden))
            cs.append(c.view(*lead, self.hidden))
        if not group:
            return out[0], (hs[0], cs[0])
        return torch.stack(out), (torch.stack(hs), torch.stack(cs))


class RecurrentPaperANet(PaperANet):
    """The DRQN of Fig. 3: PaperANet's h3 (A.9-A.12) into an LSTM (A.13), then Q (A.14).

    `forward(obs_seq, reset, state)` takes (.., T, obs_dim) and returns Q (.., T, A) and the
    state after the last step; `window_q(obs_seq, reset, last)` Q at the last steps of training
    windows (the learner's); `step(obs, state)` is one decision step (.., obs_dim) -> Q (.., A)
    and the new state. A state of None is the zero state (an episode's start).
    """

    def __init__(self, *args, lstm_hidden: int = 64, dueling: bool = False, **kwargs):
        self.lstm_hidden = int(lstm_hidden)
        super().__init__(*args, dueling=dueling, **kwargs)
        self.lstm = LSTMLayer(self.out_dim, self.lstm_hidden)

    def make_head(self, in_dim: int, dueling: bool) -> QHead:
        return QHead(self.lstm_hidden, self.n_actions, dueling)  # A.14 on h4

    def forward(
        self, obs: torch.Tensor, reset: torch.Tensor | None = None, state: State | None = None
    ) -> tuple[torch.Tensor, State]:
        """Q (.., T, A) of a sequence (.., T, obs_dim), and the state after its last step."""
        h4, state = self.lstm(self.features(obs), state, reset)
        return self.head(h4), state

    def window_q(self, obs: torch.Tensor, reset: torch.Tensor, last: int) -> torch.Tensor:
        """Q (.., last, A) at the last `last` steps of windows (.., T, obs_dim), each from a
        zero state at its last reset: what `forward(obs, reset)` gives there."""
        return self.q_at(*align_windows(obs, reset, last))

    def q_at(self, obs: torch.Tensor, at: torch.Tensor) -> torch.Tensor:
        """Q (.., k, A) at steps `at` (.., k) of sequences without resets (`align_windows`)."""
        h4 = self.lstm(self.features(obs))[0]
        return self.head(h4.gather(-2, at.unsqueeze(-1).expand(*at.shape, h4.shape[-1])))

    def step(self, obs: torch.Tensor, state: State | None = None) -> tuple[torch.Tensor, State]:
        """One decision: Q (.., A) of obs (.., obs_dim) after `state`, and the new state."""
        gx = self.lstm.project(self.features(obs))
        if state is None:
            state = self.lstm.zero_state(obs.shape[:-1], obs)
        state = self.lstm.cell(gx, state)
        return self.head(state[0]), state


def align_windows(
    obs: torch.Tensor, reset: torch.Tensor, last: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Windows (.., T, D) with resets (.., T) as sequences without: each is shifted so that its
    last reset comes first (its tail repeats its last observation), with the steps (.., last)
    where its last `last` steps now are. An LSTM from a zero state gives there what it gives
    the unshifted window with its resets (a causal layer never sees the tail), so the whole
    batch runs in `torch.lstm` without a step-by-step mask."""
    T = obs.shape[-2]
    steps = torch.arange(T, device=obs.device)
    r = torch.where(reset, steps, 0).amax(-1, keepdim=True)  # (.., 1): the last reset
    if bool(r.any()):
        at = (steps + r).clamp_max(T - 1)
        obs = obs.gather(-2, at.unsqueeze(-1).expand(*at.shape, obs.shape[-1]))
    return obs, (T - 1 - r) - torch.arange(last - 1, -1, -1, device=obs.device)


def build_paper_a_network(config, layout, n_actions: int) -> PaperANet:
    """The network `config` (a PaperAConfig, or a DRQNConfig: recurrent) describes for a
    car-set `layout` (tram.sim.layout.ObservationLayout)."""
    kw = dict(
        car_hidden=config.car_hidden,
        ego_hidden=config.ego_hidden,
        joint_hidden=config.joint_hidden,
        shared=config.shared,
        car_ego_dim=config.car_ego_dim,
        dropout=config.dropout,
        dropout_joint=config.dropout_joint,
        dueling=config.dueling,
    )
    dims = (int(layout.ego_dim), int(layout.car_features), int(layout.n_cars), int(n_actions))
    if hasattr(config, "lstm_hidden"):
        return RecurrentPaperANet(*dims, lstm_hidden=config.lstm_hidden, **kw)
    return PaperANet(*dims, **kw)
