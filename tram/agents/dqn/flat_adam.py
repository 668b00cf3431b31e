"""Adam over one flat buffer: the same update as `torch.optim.Adam(fused=True)`, in one kernel call.

A small network has a handful of parameter tensors of a few thousand numbers each, so torch's
step (per-tensor state lists, `_foreach_add_` on the step counters, the fused kernel over a
tensor list, the profiling wrapper) and `zero_grad` cost ~0.4 ms of a ~1.3 ms DQN update at
batch 128 (bench/bench_dqn.py, torch profiler). Here the parameters, their gradients and both
moment estimates are views of one contiguous buffer each; a step is one `_fused_adam_` call
on those four buffers and zeroing the gradients is one `zero_()`. Adam is elementwise, so the
numbers are those of the per-tensor fused step (tests/agents/test_flat_adam.py compares them).

The state_dict has torch's Adam layout (one state per parameter), so snapshots written by
`torch.optim.Adam` load here and the other way round.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class FlatAdam(torch.optim.Adam):
    """`torch.optim.Adam(params, lr, fused=True)` with flat parameter, gradient and moment buffers.

    Gradients are never set to None: backward accumulates into the views of the flat gradient
    buffer (autograd adds in place to an existing `.grad`), and `zero_grad` zeroes that buffer.
    """

    def __init__(self, params: Iterable[torch.nn.Parameter], lr: float = 1e-3, **kw):
        params = list(params)
        super().__init__(params, lr=lr, fused=True, **kw)
        if len(self.param_groups) != 1 or self.defaults["amsgrad"] or self.defaults["maximize"]:
            raise ValueError("FlatAdam takes one parameter group, without amsgrad or maximize")
        if len({(p.device, p.dtype) for p in params}) > 1:
            raise ValueError("FlatAdam needs every parameter on one device with one dtype")
        self._params = params
        with torch.no_grad():
            self._flat = torch.cat([p.detach().reshape(-1) for p in params])
        self._grad = torch.zeros_like(self._flat)
        self._exp_avg = torch.zeros_like(self._flat)
        self._exp_avg_sq = torch.zeros_like(self._flat)
        # the fused kernel's step counter: a float32 scalar tensor, as torch's fused Adam keeps it
        self._step = torch.zeros((), dtype=torch.float32, device=self._flat.device)
        self._started = False
        for p, flat in zip(params, self._views(self._flat), strict=True):
            p.data = flat
        for p, g in zip(params, self._views(self._grad), strict=True):
            p.grad = g

    def _views(self, buf: torch.Tensor) -> list[torch.Tensor]:
        out, start = [], 0
        for p in self._params:
            out.append(buf[start : start + p.numel()].view(p.shape))
            start += p.numel()
        return out

    def _link_state(self) -> None:
        """Per-parameter state entries that are views of the flat moments (torch's layout)."""
        ms, vs = self._views(self._exp_avg), self._views(self._exp_avg_sq)
        for p, m, v in zip(self._params, ms, vs, strict=True):
            self.state[p] = {"step": self._step, "exp_avg": m, "exp_avg_sq": v}

    def zero_grad(self, set_to_none: bool = True) -> None:  # noqa: ARG002 - grads stay views
        self._grad.zero_()

    @torch.no_grad()
    def step(self, closure=None):  # noqa: ANN001 - torch's signature
        if closure is not None:
            raise ValueError("FlatAdam.step takes no closure")
        if not self._started:
            self._link_state()
            self._started = True
        g = self.param_groups[0]
        beta1, beta2 = g["betas"]
        self._step.add_(1)
        torch._fused_adam_(
            [self._flat],
            [self._grad],
            [self._exp_avg],
            [self._exp_avg_sq],
            [],
            [self._step],
            amsgrad=False,
            lr=g["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=g["weight_decay"],
            eps=g["eps"],
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )
        return None

    # keep torch's profiling wrapper off the step: it costs as much as the kernel
    step.hooked = True

    def load_state_dict(self, state_dict: dict) -> None:
        super().load_state_dict(state_dict)  # checks the layout, fills self.state with copies
        loaded = [self.state.get(p, {}) for p in self._params]
        if any(loaded) and not all(loaded):
            raise ValueError("FlatAdam: the state holds moments for only some parameters")
        if all(loaded):
            with torch.no_grad():
                for s, m, v in zip(
                    loaded, self._views(self._exp_avg), self._views(self._exp_avg_sq), strict=True
                ):
                    m.copy_(s["exp_avg"])
                    v.copy_(s["exp_avg_sq"])
                self._step.fill_(float(loaded[0]["step"]))
            self._started = True
            self._link_state()
        else:
            self._exp_avg.zero_()
            self._exp_avg_sq.zero_()
            self._step.zero_()
            self._started = False
            self.state.clear()
