"""Adaptive density control (clone / split / prune), usable with every splatter backend.

Our own implementation of the rules of 3DGS (Kerbl et al. 2023) with gsplat ``DefaultStrategy``'s
default thresholds. It needs only the :class:`~gautoao_core.interfaces.RasterOutput` metadata
contract (``means2d`` with its gradient, ``radii``, ``width``, ``height``, ``n_cameras``), so the
``torch-ref``, ``cpu`` and ``gsplat`` backends all work with it (gsplat with ``packed: false``, the
default, so that ``radii`` is (C, N, 2)).

Parameters are a dict of ``torch.nn.Parameter`` whose first dimension is N: ``means`` (N,3),
``quats`` (N,4), ``scales`` (N,3) **log** scales, ``opacities`` (N,) **logits**, plus any number
of per-Gaussian extras (colours, features). ``optimizers`` maps the same names to optimizers that
hold exactly that one parameter (gsplat's convention); their per-parameter state (Adam's moments)
is carried over, new Gaussians start with zero state.

Loop::

    strategy = DensifyStrategy(DensifyOptions(), scene_scale=1.0)
    state = strategy.initialize_state()
    for step in range(iters):
        out = splatter.rasterize(...)
        strategy.step_pre_backward(out.meta)          # retains means2d's gradient
        loss.backward()
        strategy.step_post_backward(params, optimizers, state, step, out.meta)
        for opt in optimizers.values(): opt.step(); opt.zero_grad()
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, Field

if TYPE_CHECKING:
    import torch


class DensifyOptions(BaseModel):
    """Thresholds of the density control (defaults = gsplat DefaultStrategy / 3DGS paper)."""

    model_config = ConfigDict(extra="forbid")

    prune_opa: float = Field(0.005, gt=0, lt=1, description="prune Gaussians whose opacity is below this")
    grow_grad2d: float = Field(0.0002, gt=0, description=(
        "grow Gaussians whose mean screen-space gradient norm (in NDC-like units: pixels x 2/size) exceeds this"))
    grow_scale3d: float = Field(0.01, gt=0, description=(
        "below this largest scale (x scene_scale) a growing Gaussian is cloned, above it is split"))
    prune_scale3d: float = Field(0.1, gt=0, description="after the first opacity reset, prune Gaussians larger than this (x scene_scale)")
    split_samples: int = Field(2, ge=2, description="Gaussians a split one is replaced by")
    split_shrink: float = Field(1.6, gt=1, description="scales of split Gaussians are divided by this")
    refine_start_iter: int = Field(500, ge=0, description="first step at which to densify")
    refine_stop_iter: int = Field(15000, ge=0, description="no densification from this step on")
    refine_every: int = Field(100, ge=1, description="densify every this many steps")
    reset_every: int = Field(3000, ge=1, description="clamp opacities to 2 x prune_opa every this many steps")
    pause_refine_after_reset: int = Field(0, ge=0, description="skip densification for this many steps after a reset")


def _logit(p: torch.Tensor) -> torch.Tensor:
    import torch

    return torch.log(p / (1 - p))


class DensifyStrategy:
    """Clone / split / prune (see module docstring)."""

    def __init__(self, options: DensifyOptions | None = None, scene_scale: float = 1.0) -> None:
        self.options = options or DensifyOptions()
        self.scene_scale = float(scene_scale)

    def initialize_state(self) -> dict[str, Any]:
        return {"grad2d": None, "count": None}

    def step_pre_backward(self, meta: dict[str, Any]) -> None:
        """Keep the gradient of ``meta['means2d']`` (call before ``loss.backward()``)."""
        meta["means2d"].retain_grad()

    def step_post_backward(self, params: dict, optimizers: dict, state: dict[str, Any], step: int,
                           meta: dict[str, Any]) -> dict[str, int]:
        """Accumulate statistics and, on refine steps, grow/prune. Returns counts of what changed."""
        o = self.options
        done = {"cloned": 0, "split": 0, "pruned": 0}
        if step >= o.refine_stop_iter:
            return done
        self._accumulate(state, meta, params["means"].shape[0])
        if step > o.refine_start_iter and step % o.refine_every == 0 and step % o.reset_every >= o.pause_refine_after_reset:
            done["cloned"], done["split"] = self._grow(params, optimizers, state)
            done["pruned"] = self._prune(params, optimizers, state, step)
            state["grad2d"].zero_()
            state["count"].zero_()
        if step > 0 and step % o.reset_every == 0:
            self._reset_opacity(params, optimizers)
        return done

    # -- statistics -------------------------------------------------------------------------
    def _accumulate(self, state: dict, meta: dict, n: int) -> None:
        import torch

        g = meta["means2d"].grad
        if g is None:
            raise RuntimeError("means2d has no gradient: call step_pre_backward(meta) before loss.backward()")
        g = g.detach().clone()
        C = int(meta.get("n_cameras", g.shape[0]))
        g[..., 0] *= meta["width"] / 2.0 * C  # to NDC-like units, as gsplat does
        g[..., 1] *= meta["height"] / 2.0 * C
        if state["grad2d"] is None or state["grad2d"].shape[0] != n:
            state["grad2d"] = torch.zeros(n, device=g.device)
            state["count"] = torch.zeros(n, device=g.device)
        vis = (meta["radii"] > 0).all(dim=-1)  # (C, N)
        norms = g.norm(dim=-1) * vis
        state["grad2d"] += norms.sum(dim=0)
        state["count"] += vis.sum(dim=0).to(state["count"].dtype)

    # -- topology changes --------------------------------------------------------------------
    def _grow(self, params: dict, optimizers: dict, state: dict) -> tuple[int, int]:
        import torch

        o = self.options
        avg = state["grad2d"] / state["count"].clamp_min(1)
        high = avg > o.grow_grad2d
        big = torch.exp(params["scales"].detach()).amax(dim=-1) > o.grow_scale3d * self.scene_scale
        clone = high & ~big
        split = high & big
        n_clone, n_split = int(clone.sum()), int(split.sum())
        if n_clone:
            idx = clone.nonzero().squeeze(1)
            _edit(params, optimizers, lambda name, p: torch.cat([p, p[idx]]),
                  lambda name, s: torch.cat([s, torch.zeros_like(s[idx])]))
            _extend_state(state, idx)
            split = torch.cat([split, torch.zeros(n_clone, dtype=torch.bool, device=split.device)])
        if n_split:
            self._split(params, optimizers, state, split)
        return n_clone, n_split

    def _split(self, params: dict, optimizers: dict, state: dict, mask: torch.Tensor) -> None:
        import torch

        from .projection import quat_to_rotmat

        o = self.options
        k = o.split_samples
        idx = mask.nonzero().squeeze(1)
        keep = (~mask).nonzero().squeeze(1)
        scales = torch.exp(params["scales"].detach()[idx])  # (S, 3)
        rot = quat_to_rotmat(params["quats"].detach()[idx])  # (S, 3, 3)
        offs = torch.einsum("sij,ksj->ksi", rot, scales[None] * torch.randn(k, *scales.shape, device=scales.device))
        new_means = (params["means"].detach()[idx][None] + offs).reshape(-1, 3)
        new_scales = torch.log(scales / o.split_shrink).repeat(k, 1)

        def new_rows(name: str, p: torch.Tensor) -> torch.Tensor:
            if name == "means":
                rows = new_means
            elif name == "scales":
                rows = new_scales
            else:
                rows = p[idx].repeat((k,) + (1,) * (p.dim() - 1))
            return torch.cat([p[keep], rows.to(p.dtype)])

        _edit(params, optimizers, new_rows,
              lambda name, s: torch.cat([s[keep], torch.zeros((k * idx.numel(),) + s.shape[1:], dtype=s.dtype, device=s.device)]))
        for key in ("grad2d", "count"):
            state[key] = torch.cat([state[key][keep], torch.zeros(k * idx.numel(), device=state[key].device)])

    def _prune(self, params: dict, optimizers: dict, state: dict, step: int) -> int:
        import torch

        o = self.options
        drop = torch.sigmoid(params["opacities"].detach()) < o.prune_opa
        if step > o.reset_every:
            drop |= torch.exp(params["scales"].detach()).amax(dim=-1) > o.prune_scale3d * self.scene_scale
        n = int(drop.sum())
        if n:
            keep = (~drop).nonzero().squeeze(1)
            _edit(params, optimizers, lambda name, p: p[keep], lambda name, s: s[keep])
            for key in ("grad2d", "count"):
                state[key] = state[key][keep]
        return n

    def _reset_opacity(self, params: dict, optimizers: dict) -> None:
        import torch

        cap = _logit(torch.tensor(2.0 * self.options.prune_opa)).item()

        def fn(name: str, p: torch.Tensor) -> torch.Tensor:
            return p.clamp_max(cap) if name == "opacities" else p

        _edit(params, optimizers, fn, lambda name, s: torch.zeros_like(s) if name == "opacities" else s,
              names=["opacities"])


def _extend_state(state: dict, idx: torch.Tensor) -> None:
    import torch

    for key in ("grad2d", "count"):
        state[key] = torch.cat([state[key], state[key][idx]])


def _edit(params: dict, optimizers: dict, param_fn: Callable, state_fn: Callable, names: list[str] | None = None) -> None:
    """Replace each parameter by ``param_fn(name, old)`` and every per-row optimizer state
    tensor by ``state_fn(name, old_state)``; scalar state (Adam's ``step``) is kept."""
    import torch

    for name in names or list(params.keys()):
        old = params[name]
        new = torch.nn.Parameter(param_fn(name, old.detach()), requires_grad=old.requires_grad)
        opt = optimizers.get(name)
        if opt is not None:
            for group in opt.param_groups:
                group["params"] = [new if p is old else p for p in group["params"]]
            st = opt.state.pop(old, None)
            if st is not None:
                opt.state[new] = {k: (state_fn(name, v) if torch.is_tensor(v) and v.dim() > 0 and v.shape[0] == old.shape[0]
                                      else v) for k, v in st.items()}
        params[name] = new


def scene_scale_of(means: torch.Tensor, camera_centres: torch.Tensor | None = None) -> float:
    """A scene size for the scale thresholds: 1.1 x the largest camera distance from the camera
    centroid (3DGS), or the Gaussians' spread when no cameras are given."""
    import torch

    pts = camera_centres if camera_centres is not None else means.detach()
    centre = pts.mean(dim=0)
    r = float(torch.linalg.norm(pts - centre, dim=-1).max())
    return 1.1 * r if math.isfinite(r) and r > 0 else 1.0
