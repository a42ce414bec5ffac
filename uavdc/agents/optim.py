"""Adam with the fused CPU kernel, called directly (the same numbers as
``torch.optim.Adam(params, lr, fused=True)``, without the optimiser framework around it).

Why not ``torch.optim.Adam`` itself: the agents take one optimiser step per environment step,
and around the one ``torch._fused_adam_`` kernel call ``Adam.step`` spends about 0.1 ms in
Python (hooks, grouping the tensors by device and dtype, the dynamo-disable wrapper), a few
per cent of a training step at the default sizes. And the first ``torch.optim`` optimiser
built in a process imports ``torch._dynamo`` (``Optimizer.__init__`` is wrapped by
``torch._compile._disable_dynamo``, which imports it on first call): about 1 s, whatever
the flags (fused, foreach or for-loop), once per process.

:class:`FusedAdam` keeps the same state (``step`` as a float32 0-d tensor, shared by all
parameters since they always step together, ``exp_avg`` and ``exp_avg_sq`` per parameter) and
calls the same kernel with the same arguments as ``torch.optim.adam._fused_adam``; ``tests/test_agents.py``
checks that the parameters match ``torch.optim.Adam(fused=True)`` bit for bit. ``state_dict``
uses ``torch.optim.Adam``'s layout, so either can load the other's.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch

__all__ = ["FusedAdam"]


class FusedAdam:
    """Adam (Kingma and Ba 2015) without weight decay or amsgrad, one fused kernel per step.

    Only what the agents use: one parameter group, ``zero_grad`` (set to None), ``step``,
    ``state_dict`` / ``load_state_dict``. Every parameter must have a gradient at ``step``.
    """

    def __init__(self, params: Iterable[torch.Tensor], lr: float,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = list(params)
        if not self.params:
            raise ValueError("FusedAdam: empty parameter list")
        if not lr > 0:
            raise ValueError(f"lr={lr!r}: must be > 0")
        self.lr = float(lr)
        self.betas = (float(betas[0]), float(betas[1]))
        self.eps = float(eps)
        self._data = [p.detach() for p in self.params]
        # one step counter, listed once per parameter as the kernel wants (all steps are equal)
        self._step = torch.zeros((), dtype=torch.float32)
        self.steps = [self._step] * len(self.params)
        self._grad_scale = torch.ones((), dtype=torch.float32)
        self.exp_avgs = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self._data]
        self.exp_avg_sqs = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self._data]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self, grads: list[torch.Tensor] | None = None, grad_scale: float | None = None) -> None:
        """One Adam step with ``grads`` (one per parameter, in order; default: each ``.grad``),
        divided by ``grad_scale`` first when given (inside the kernel, no extra pass over the
        gradients: gradient clipping passes ``norm / max_norm``). The kernel may overwrite
        ``grads``."""
        if grads is None:
            grads = [p.grad for p in self.params]
        scale = None
        if grad_scale is not None:
            scale = self._grad_scale
            scale.fill_(grad_scale)
        self._step.add_(1)
        torch._fused_adam_(self._data, grads, self.exp_avgs, self.exp_avg_sqs, [], self.steps,
                           amsgrad=False, lr=self.lr, beta1=self.betas[0], beta2=self.betas[1],
                           weight_decay=0.0, eps=self.eps, maximize=False, grad_scale=scale,
                           found_inf=None)

    # -- persistence: torch.optim.Adam's layout -------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        state = {}
        if float(self._step) > 0:                          # torch.optim.Adam: state appears at step 1
            state = {i: {"step": self._step.clone(), "exp_avg": m.clone(), "exp_avg_sq": v.clone()}
                     for i, (m, v) in enumerate(zip(self.exp_avgs, self.exp_avg_sqs))}
        group = {"lr": self.lr, "betas": self.betas, "eps": self.eps, "weight_decay": 0.0,
                 "amsgrad": False, "maximize": False, "foreach": None, "capturable": False,
                 "differentiable": False, "fused": True, "decoupled_weight_decay": False,
                 "params": list(range(len(self.params)))}
        return {"state": state, "param_groups": [group]}

    @torch.no_grad()
    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        (group,) = state_dict["param_groups"]
        if len(group["params"]) != len(self.params):
            raise ValueError(f"optimizer state for {len(group['params'])} parameters, "
                             f"this optimiser has {len(self.params)}")
        self.lr = float(group["lr"])
        self.betas = (float(group["betas"][0]), float(group["betas"][1]))
        self.eps = float(group["eps"])
        state = state_dict["state"]
        steps = {float(state[i]["step"]) for i in state}
        if len(steps) > 1:
            raise ValueError(f"optimizer state with unequal steps {sorted(steps)}: not from one run")
        self._step.fill_(steps.pop() if steps else 0.0)
        for i, (m, v) in enumerate(zip(self.exp_avgs, self.exp_avg_sqs)):
            if i in state:
                m.copy_(state[i]["exp_avg"])
                v.copy_(state[i]["exp_avg_sq"])
            else:
                m.zero_()
                v.zero_()
