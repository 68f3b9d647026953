"""Adam for the fit's parameters: torch's own Adam update, called without torch.optim's per-call layer.

A fit step updates ten small optimisers (one per Gaussian parameter, the densification strategy's
convention, and one per optional group). ``torch.optim.Adam.step`` wraps each update in profiler
hooks and grad-mode and compiler guards that cost about as much as the update itself (about 0.5 ms
of a step on 2 cores), and building the first ``torch.optim`` optimiser imports ``torch._dynamo``
(1.2-1.7 s of a run). :class:`Adam` keeps the state torch.optim.Adam keeps and calls the same
update, ``torch.optim.adam.adam`` (the functional form ``torch.optim.Adam.step`` ends in), with the
same arguments: the parameters come out bit for bit the same (tests/reconstruct/test_adam.py).
:meth:`Adam.state_dict` has torch.optim's layout, so checkpoints load into either.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

BETAS = (0.9, 0.999)


class Adam:
    """Adam over ``params`` at step ``lr`` (no weight decay, no amsgrad). ``fused``: torch's fused
    kernel (CPU and CUDA), as ``torch.optim.Adam(fused=True)``; otherwise torch picks the
    implementation as it does for ``torch.optim.Adam`` with default options.

    Attributes the densification strategy edits in place, as it does a torch optimiser's:
    ``param_groups`` (one dict with ``params`` and ``lr``) and ``state`` (tensor -> its
    ``step``, ``exp_avg``, ``exp_avg_sq``)."""

    def __init__(self, params: Iterable[Any], lr: float, *, eps: float = 1e-8, fused: bool = False) -> None:
        self.param_groups: list[dict[str, Any]] = [
            {"params": list(params), "lr": lr, "betas": BETAS, "eps": eps, "weight_decay": 0.0, "amsgrad": False,
             "maximize": False, "foreach": None, "capturable": False, "differentiable": False, "fused": fused,
             "decoupled_weight_decay": False}]
        self.state: dict[Any, dict[str, Any]] = {}

    def _new_state(self, p: Any, fused: bool) -> dict[str, Any]:
        import torch

        # as torch.optim.Adam: the step counter on the parameter's device for the fused kernel, else on the CPU
        step = (torch.zeros((), dtype=torch.float32, device=p.device) if fused
                else torch.tensor(0.0, dtype=torch.get_default_dtype()))
        return {"step": step, "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format)}

    def step(self) -> None:
        """One Adam update of every parameter that has a gradient."""
        import torch
        from torch.optim.adam import adam

        with torch.no_grad():
            for g in self.param_groups:
                params = [p for p in g["params"] if p.grad is not None]
                if not params:
                    continue
                states = []
                for p in params:
                    st = self.state.get(p)
                    if not st:
                        st = self.state[p] = self._new_state(p, g["fused"])
                    states.append(st)
                beta1, beta2 = g["betas"]
                adam(params, [p.grad for p in params], [s["exp_avg"] for s in states],
                     [s["exp_avg_sq"] for s in states], [], [s["step"] for s in states],
                     foreach=g["foreach"], capturable=False, differentiable=False, fused=g["fused"] or None,
                     grad_scale=None, found_inf=None, has_complex=False, decoupled_weight_decay=False,
                     amsgrad=False, beta1=beta1, beta2=beta2, lr=g["lr"], weight_decay=0.0, eps=g["eps"],
                     maximize=False)

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Clear the parameters' gradients (None, or zeros with ``set_to_none=False``)."""
        for g in self.param_groups:
            for p in g["params"]:
                if p.grad is None:
                    continue
                if set_to_none:
                    p.grad = None
                else:
                    p.grad.detach_().zero_()

    def state_dict(self) -> dict[str, Any]:
        """torch.optim's layout: ``state`` by parameter index, ``param_groups`` with the indices."""
        index: dict[int, int] = {}
        groups = []
        for g in self.param_groups:
            ids = [index.setdefault(id(p), len(index)) for p in g["params"]]
            groups.append({**{k: v for k, v in g.items() if k != "params"}, "params": ids})
        state = {index[id(p)]: dict(st) for p, st in self.state.items() if id(p) in index}
        return {"state": state, "param_groups": groups}

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (or a ``torch.optim.Adam`` one) onto this optimiser's parameters."""
        saved = sd["param_groups"]
        if len(saved) != len(self.param_groups) or any(
                len(s["params"]) != len(g["params"]) for s, g in zip(saved, self.param_groups, strict=True)):
            raise ValueError("the optimiser state is of other parameters (group or parameter counts differ)")
        self.state = {}
        for s, g in zip(saved, self.param_groups, strict=True):
            for k, v in s.items():
                if k != "params" and k in g:
                    g[k] = v
            for i, p in zip(s["params"], g["params"], strict=True):
                st = sd["state"].get(i)
                if st:  # moments to the parameter's dtype and device, the step counter kept as saved
                    self.state[p] = {k: (v if k == "step" else v.to(dtype=p.dtype, device=p.device)).clone()
                                     for k, v in st.items()}
