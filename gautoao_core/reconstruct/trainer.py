"""The RGB-D fit of the Gaussians in E: Adam on means, quaternions, log-scales, logit-opacities and
SH colours, with masked L1 + SSIM, depth L1, an alpha loss outside the mask (:mod:`.losses`),
densification and pruning (:class:`~gautoao_core.splat.strategy.DensifyStrategy`), a progress bar
(loss, PSNR) and checkpoints that ``--resume`` continues from.

With the background 'static' (default) the renders are composited over the scene behind the
object, estimated per pixel from the frames (:class:`.background.StaticBackground`; the camera does
not move), and the photometric loss also covers a band around each mask: a silhouette pixel mixes
object and scene, and only a composited render can match it.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GautoaoError
from ..logs import get_logger
from ..progress import progress
from .adam import Adam
from .appearance import moved_colours, se3_exp
from .background import StaticBackground
from .config import ReconstructConfig
from .data import Views
from .gaussians import PARAM_NAMES, STRATEGY_NAMES, GaussianModel
from .groups import ParamGroup
from .levels import Level
from .losses import LossWeights, image_loss, ssim_target_stats
from .plateau import PlateauStop
from .poses import world_to_camera
from .views import camera_tensors, crop_view, dilate_masks, view_boxes


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run with ``n`` torch intra-op threads (0 = leave as is), restoring the setting after.

    The splatter's numba kernels use the cores themselves; torch's thread pool spinning next to
    them made every small torch op (SSIM convolutions, padding) 5-10x slower on 2 cores.
    """
    import torch

    old = torch.get_num_threads()
    if n > 0:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


@dataclass
class FitResult:
    model: GaussianModel
    extent: float
    steps: int
    seconds: float
    history: list[dict] = field(default_factory=list)
    densify_log: list[dict] = field(default_factory=list)
    #: learned shading (light_W, ambient, diffuse) or None
    shading: dict[str, Any] | None = None
    #: learned camera correction (4x4, T_E_C corrected = T_E_C @ this, the same for every frame) or None
    camera_correction: np.ndarray | None = None
    #: the static background the renders were composited over in the loss (background mode 'static') or None
    background: StaticBackground | None = None


log = get_logger(__name__)
#: Memory the fit may spend on the SSIM statistics of its targets (kept per view).
SSIM_CACHE_BYTES = 512 * 2**20
#: Layout of the checkpoint; one of another layout is from another fit (started over).
CHECKPOINT_FORMAT = 2


class Fitter:
    """Fits a GaussianModel to ``views`` with ``splatter`` (see module docstring).

    ckpt_path: where checkpoints go (None = no checkpoints). ``run(resume=True)`` continues from
    the checkpoint if one exists and matches this fit (same views and iterations).
    """

    def __init__(self, views: Views, splatter: Any, cfg: ReconstructConfig, init: GaussianModel, extent: float, *,
                 seed: int = 0, ckpt_path: Path | None = None, iterations: int | None = None,
                 R_W_C: np.ndarray | None = None) -> None:
        import torch

        from ..splat.strategy import DensifyStrategy

        self.views, self.splatter, self.cfg, self.fc = views, splatter, cfg, cfg.fit
        self.iterations = iterations or cfg.iterations
        self.extent = float(extent)
        self.ckpt_path, self.seed = ckpt_path, seed
        self.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)  # the strategy samples split positions with torch's global generator
        self.step = 0
        self.stopped = False  # stopped on a plateau of the loss (reconstruct.fit.plateau) before iterations
        self.order: list[int] = []
        self.history: list[dict] = []
        self.densify_log: list[dict] = []
        self.groups: dict[str, ParamGroup] = {}  # the optional parameter groups, by name
        self._set_params({STRATEGY_NAMES[k]: v for k, v in init.validate().torch_params().items()})
        self.strategy = DensifyStrategy(self.fc.densify.strategy_options(self.iterations), scene_scale=self.extent)
        self.sstate = self.strategy.initialize_state()
        self._ssim_targets: dict[tuple[int, int], tuple[Any, Any]] = {}  # (level factor, view) -> ssim_target_stats
        self._ssim_bytes = 0
        # the specular prior's (N, k) nearest Gaussians and graph Laplacian, kept while N holds
        self._neighbours: np.ndarray | None = None
        self._laplacian: Any = None
        # Dataset tensors once (float32): a batch is an index into them.
        self.rgb = torch.from_numpy(views.rgb)
        self.depth = torch.from_numpy(views.depth)[..., None]
        self.mask = torch.from_numpy(views.mask)[..., None].float()
        self.vm, self.Ks = camera_tensors(views.T_E_C, views.intrinsics.K)
        self.boxes = view_boxes(views.mask, self.fc.crop, self.fc.crop_margin)
        # Static background: edge pixels mix object and scene, so the loss composites renders over
        # the scene and also covers a band around the mask (where the alpha loss is lifted).
        self.background: StaticBackground | None = None
        self.bg = self.band = None
        self.bg_unseen = self.bg_seen = None  # learned colours of the pixels without an estimate
        bc = self.fc.background
        if bc.mode == "static" and len(views) >= 3:
            background = StaticBackground.estimate(views.rgb, views.mask, bc.clearance_px, bc.min_frames,
                                                   min_agreement=bc.min_agreement)
            if background.static:
                self.background = background
                self.bg = torch.from_numpy(background.rgb)[None]
                band = dilate_masks(views.mask, bc.band_px) & ~views.mask.astype(bool)
                if bc.learn_unseen and not background.valid.all():
                    # one colour per unseen pixel, shared by all frames; starts black (= the 'black' fit)
                    self.bg_seen = torch.from_numpy(background.valid)[None, ..., None]
                    self.bg_unseen = torch.nn.Parameter(torch.zeros_like(self.bg))
                    unseen = self.bg_unseen

                    def clamp() -> None:
                        with torch.no_grad():
                            unseen.clamp_(0, 1)

                    self.register(ParamGroup.adam("background", {"unseen": unseen}, bc.lr, clamp))
                else:
                    band &= background.valid[None]
                self.band = torch.from_numpy(band)[..., None].float()
                learned = "; the others are learned" if self.bg_unseen is not None else ""
                log.info(f"static background known at {100 * background.valid.mean():.0f} % of the "
                         f"pixels (median of {len(views)} frames){learned}")
            else:
                log.warning(f"the camera seems to have moved: only {100 * background.agreement:.0f} % of "
                            f"the pixels clear of the object look the same across frames (reconstruct.fit.background."
                            f"min_agreement {bc.min_agreement}); fitting over black as with reconstruct.fit.background.mode: "
                            "black")
        # The targets at full size and, for coarse-to-fine (reconstruct.fit.coarse), block-averaged.
        full = Level(self.rgb, self.depth, self.mask, self.Ks, self.boxes, self.band, self.bg, self.bg_seen)
        self.levels = [full] if self.fc.coarse.factor == 1 else [full, full.coarse(self.fc.coarse.factor)]
        self.coarse_until = self.fc.coarse.coarse_until(self.iterations)
        self.centres = torch.from_numpy(views.T_E_C[:, :3, 3].astype(np.float32))
        # Shading with a light fixed in W needs the camera's rotation in W (static camera captures).
        self.R_E_W = None
        self.shading: dict[str, Any] | None = None
        if self.fc.shading.model in ("lambert", "phong") and R_W_C is not None:
            R_W_C = np.asarray(R_W_C, np.float64)[:3, :3]
            self.R_E_W = torch.from_numpy((views.T_E_C[:, :3, :3] @ R_W_C.T).astype(np.float32))
            toward_cam = R_W_C @ np.array([0.0, -0.5, -1.0])  # initial guess: from the camera, a little above
            self.shading = {"light_W": torch.nn.Parameter(torch.tensor(toward_cam / np.linalg.norm(toward_cam),
                                                                       dtype=torch.float32)),
                            "ambient": torch.nn.Parameter(torch.tensor(0.5)),
                            "diffuse": torch.nn.Parameter(torch.tensor(0.5))}
            self.register(ParamGroup.adam("shading", self.shading, self.fc.shading.lr))
        # One correction of the camera extrinsic shared by all frames: a hand-eye (T_W_C) error moves
        # every T_E_C = inv(T_W_E) @ T_W_C by the same camera-frame transform, which SfM-free poses
        # cannot see but the photometric fit can. Applied to the Gaussians per view (the splatters
        # give no gradient to viewmats): rendering M_k @ G with viewmat V_k = rendering G from T_E_C_k @ delta.
        self.cam_xi = None
        if self.cfg.poses.extrinsic.optimise and len(views) >= 3:
            self.cam_xi = torch.nn.Parameter(torch.zeros(6, dtype=torch.float32))
            self.register(ParamGroup.adam("extrinsic", {"xi": self.cam_xi}, self.cfg.poses.extrinsic.lr))
            self.T_C_E = torch.from_numpy(world_to_camera(views.T_E_C).astype(np.float32))
            self.T_E_C = torch.from_numpy(np.asarray(views.T_E_C, np.float32))

    def register(self, group: ParamGroup) -> None:
        """Optimise ``group`` with the Gaussians: stepped after them every step, and checkpointed."""
        if group.name in self.groups:
            raise ValueError(f"a parameter group named {group.name!r} is registered already")
        self.groups[group.name] = group

    # -- the Gaussians' parameters and optimisers (one Adam per parameter, the strategy's convention)
    def _lrs(self) -> dict[str, float]:
        o, sh = self.fc.optim, self.fc.shading
        return {"means": o.lr_means * self.extent, "quats": o.lr_quats, "scales": o.lr_scales,
                "opacities": o.lr_opacities, "sh0": o.lr_colors, "sh_rest": o.lr_sh, "normals": sh.lr_normals,
                "specular": sh.lr_specular}

    def _set_params(self, tensors: dict[str, Any]) -> None:
        import torch

        self.params = {k: torch.nn.Parameter(v.detach().clone()) for k, v in tensors.items()}
        lrs = self._lrs()
        # fused: one kernel per parameter instead of a dozen ops (about 1 ms a step at 18k Gaussians)
        self.opts = {k: Adam([p], lr=lrs[k], eps=1e-15, fused=p.device.type in ("cpu", "cuda"))
                     for k, p in self.params.items()}

    def model_params(self) -> dict[str, Any]:
        """The parameters under the GaussianModel names (means, quats, log_scales, ...)."""
        return {k: self.params[STRATEGY_NAMES[k]] for k in PARAM_NAMES}

    def _lr_schedule(self) -> None:
        # Means: exponential decay to 1% over the fit (3DGS), the rest constant.
        frac = min(self.step / max(self.iterations, 1), 1.0)
        for g in self.opts["means"].param_groups:
            g["lr"] = self.fc.optim.lr_means * self.extent * (0.01 ** frac)

    @property
    def densify_until(self) -> int:
        return self.fc.densify.stop_step(self.iterations)

    # -- one step
    def _loss(self, k: int, with_psnr: bool = True) -> tuple[Any, float, dict, float]:
        """Loss of view k (cropped to its mask box). Returns (loss, PSNR on the mask (NaN unless
        ``with_psnr``), meta, mask fraction)."""
        import torch

        mp = self.model_params()
        lv = self.level
        x0, y0, x1, y1 = (int(v) for v in lv.boxes[k])
        vm, Ks, w, h = crop_view(self.vm, lv.Ks, k, lv.boxes[k])
        shading = None if self.shading is None else {**self.shading, "model": self.fc.shading.model}
        R_E_W = None if self.R_E_W is None else self.R_E_W[k]
        M = None
        if self.cam_xi is not None and self.step >= self.cfg.poses.extrinsic.from_step:
            # extrinsic lr is in (rad, extent units): scale the translation by the object's extent
            xi = torch.cat([self.cam_xi[:3], self.cam_xi[3:] * self.extent])
            M = self.T_E_C[k] @ torch.linalg.inv(se3_exp(xi)) @ self.T_C_E[k]
        means, quats, colors = moved_colours(mp, self.centres[k], shading, R_E_W, M, fused=self.fc.fused_cpu)
        scales, opac = torch.exp(mp["log_scales"]), torch.sigmoid(mp["logit_opacities"])
        out = self.splatter.rasterize(means, quats, scales, opac, colors, vm, Ks, w, h)
        gt, m, dgt = (t[k:k + 1, y0:y1, x0:x1] for t in (lv.rgb, lv.mask, lv.depth))
        band = bg = None
        if lv.bg is not None and lv.band is not None:  # set together
            band = lv.band[k:k + 1, y0:y1, x0:x1]
            bg = lv.bg[:, y0:y1, x0:x1]
            if self.bg_unseen is not None and lv.bg_seen is not None:
                bg = torch.where(lv.bg_seen[:, y0:y1, x0:x1], bg, self._unseen_at(lv)[:, y0:y1, x0:x1])
        lc = self.fc.loss
        weights = LossWeights(lc.ssim_weight, lc.depth_weight, lc.alpha_weight, self.extent)
        loss, mse = image_loss(out.colors, out.alphas, out.depths, gt, m, band, bg, dgt, weights,
                               fused=self.fc.fused_cpu, ssim_stats=lambda: self._ssim_stats((lv.factor, k), gt, m, band))
        psnr = 10 * math.log10(1.0 / max(float(mse), 1e-12)) if with_psnr else float("nan")
        msum = float(m.sum())
        return loss, psnr, out.meta, max(msum, 1.0) / float(m[..., 0].numel())

    @property
    def level(self) -> Level:
        """The targets this step fits: the coarse level until ``coarse_until``, then full size."""
        return self.levels[-1] if self.step < self.coarse_until else self.levels[0]

    def _unseen_at(self, lv: Level) -> Any:
        """The learned unseen-background colours (1, H, W, 3) at ``lv``'s size (block means, differentiable)."""
        import torch.nn.functional as F

        if self.bg_unseen is None or lv.factor == 1:
            return self.bg_unseen
        return F.avg_pool2d(self.bg_unseen.permute(0, 3, 1, 2), lv.factor).permute(0, 2, 3, 1)

    def _ssim_stats(self, k: tuple[int, int], gt: Any, m: Any, band: Any) -> tuple[Any, Any]:
        """SSIM statistics of the loss target of view k[1] at level factor k[0] (torch loss only): the
        same crop of the same view every time it comes up, so they are kept while they fit in SSIM_CACHE_BYTES."""
        import torch

        stats = self._ssim_targets.get(k)
        if stats is None:
            gt_r = gt * (m if band is None else m + band)
            with torch.no_grad():
                stats = ssim_target_stats(gt_r)
            if self._ssim_bytes + 8 * gt_r.numel() <= SSIM_CACHE_BYTES:
                self._ssim_targets[k] = stats
                self._ssim_bytes += 8 * gt_r.numel()
        return stats

    @property
    def _specular_prior_on(self) -> bool:
        return self.shading is not None and self.fc.shading.model == "phong" and self.fc.shading.specular_smoothness > 0

    def _specular_prior(self) -> tuple[float, np.ndarray] | None:
        """Value and gradient (float64 (N, 2), w.r.t. ``params['specular']``) of the mean squared
        difference of each Gaussian's highlight (logit strength, log shininess) from those of its nearest
        neighbours (reconstruct.fit.shading.specular_smoothness, before its weight); None below two Gaussians.

        With A the directed neighbour graph and L = D - (A + A^T) its Laplacian, the sum over the edges
        of |s_i - s_j|^2 is trace(s^T L s) and its gradient 2 L s: one sparse product, where autograd
        through a gather of the neighbours cost 8 ms a step at 18k Gaussians."""
        import scipy.sparse as sps
        from scipy.spatial import cKDTree

        n = self.params["means"].shape[0]
        k = min(self.fc.shading.specular_neighbours, n - 1)
        if k < 1:
            return None
        if self._laplacian is None or self._laplacian.shape[0] != n or self.step % 50 == 0:
            pts = self.params["means"].detach().cpu().numpy()
            self._neighbours = np.asarray(cKDTree(pts).query(pts, k=k + 1)[1][:, 1:], np.int64)
            A = sps.csr_matrix((np.ones(n * k), (np.repeat(np.arange(n), k), self._neighbours.ravel())), shape=(n, n))
            W = A + A.T
            self._laplacian = (sps.diags(np.asarray(W.sum(1)).ravel()) - W).tocsr()
        sp = self.params["specular"].detach().cpu().numpy().astype(np.float64)
        Ls = self._laplacian @ sp
        terms = n * k * sp.shape[1]  # the mean runs over every (Gaussian, neighbour, parameter)
        return float((sp * Ls).sum()) / terms, 2.0 * Ls / terms

    def _next_view(self) -> int:
        if not self.order:
            self.order = self.rng.permutation(len(self.views)).tolist()
        return int(self.order.pop())

    # -- checkpoints
    def _fingerprint(self) -> dict:
        return {"format": CHECKPOINT_FORMAT, "names": list(self.views.names), "iterations": self.iterations,
                "size": [self.views.width, self.views.height]}

    def save_checkpoint(self) -> None:
        import torch

        if self.ckpt_path is None:
            return
        state = {"step": self.step, "fingerprint": self._fingerprint(), "extent": self.extent,
                 "params": {k: v.detach().clone() for k, v in self.params.items()},
                 "opts": {k: o.state_dict() for k, o in self.opts.items()}, "strategy": self.sstate,
                 "groups": {name: g.state_dict() for name, g in self.groups.items()},
                 "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "order": list(self.order),
                 "history": self.history, "densify_log": self.densify_log, "stopped": self.stopped}
        self.ckpt_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.ckpt_path.with_name(self.ckpt_path.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.ckpt_path)

    def load_checkpoint(self) -> bool:
        """Restore from ``ckpt_path``; False when there is none or it belongs to another fit."""
        import torch

        if self.ckpt_path is None or not self.ckpt_path.exists():
            return False
        try:  # weights_only: a checkpoint is data, and unpickling anything else could run code
            state = torch.load(self.ckpt_path, map_location="cpu", weights_only=True)
        except Exception as exc:  # tampered, truncated or from another program: never fall back to full pickle
            raise GautoaoError(f"checkpoint {self.ckpt_path} does not load as plain tensors and containers "
                               f"({type(exc).__name__}); delete it, or rerun without --resume to start the fit over") from exc
        if not isinstance(state, dict) or state.get("fingerprint") != self._fingerprint():
            log.warning(f"checkpoint {self.ckpt_path} is from another fit (frames or iterations differ); "
                        "starting over")
            return False
        missing = sorted({"step", "extent", "params", "opts", "strategy", "groups", "rng", "torch_rng", "order",
                          "history", "densify_log"} - set(state))
        if missing:
            raise GautoaoError(f"checkpoint {self.ckpt_path} lacks {', '.join(missing)}; delete it, or rerun without "
                               "--resume to start the fit over")
        self.extent = float(state["extent"])
        self._set_params(state["params"])
        for k, o in self.opts.items():
            o.load_state_dict(state["opts"][k])
        for name, g in self.groups.items():
            if name in state["groups"]:
                g.load_state_dict(state["groups"][name])
        self.step = int(state["step"])
        self.stopped = bool(state.get("stopped", False))
        self.sstate = state["strategy"]
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.order = list(state["order"])
        self.history, self.densify_log = list(state["history"]), list(state["densify_log"])
        log.info(f"resumed the fit at step {self.step}/{self.iterations} from {self.ckpt_path}")
        return True

    # -- the loop
    def run(self, resume: bool = False, stop_at: int | None = None) -> FitResult:
        """Optimise until ``iterations`` (or ``stop_at``, used to test resuming)."""
        with torch_threads(self.fc.torch_threads):
            return self._run(resume, stop_at)

    def _run(self, resume: bool, stop_at: int | None) -> FitResult:
        import torch

        t0 = time.perf_counter()
        if resume:
            self.load_checkpoint()
        end = min(self.iterations, stop_at) if stop_at is not None else self.iterations
        if self.stopped:  # the checkpoint is of a fit that stopped on a plateau: it is finished
            end = self.step
        first = self.step
        pc = self.fc.plateau
        # fed only once densification is over: until then new Gaussians make the loss jump
        plateau = PlateauStop(pc.window, pc.min_gain) if pc.window > 0 else None
        bar = progress(range(self.step, end), desc="fit", unit="step", total=end - self.step)
        loss_f = psnr = float("nan")
        for _ in bar:
            self._lr_schedule()
            # the batch PSNR is only logged every 10 steps (and at the end)
            logged = (self.step + 1) % 10 == 0 or self.step + 1 == end
            loss, psnr, meta, mask_frac = self._loss(self._next_view(), with_psnr=logged)
            loss_f = float(loss.detach())
            if not math.isfinite(loss_f):
                raise GautoaoError(f"the fit diverged at step {self.step} (loss {loss_f}); lower the learning rates "
                                   "(reconstruct.fit.optim)")
            densify = self.step < self.densify_until and len(self.params["means"]) < self.fc.densify.max_gaussians
            if densify:
                self.strategy.step_pre_backward(meta)
            loss.backward()
            if self._specular_prior_on:
                # its gradient is added by hand (see _specular_prior), before densification changes N
                prior = self._specular_prior()
                if prior is not None:
                    w = self.fc.shading.specular_smoothness
                    sp = self.params["specular"]
                    g = torch.from_numpy((w * prior[1]).astype(np.float32)).to(sp.device)
                    sp.grad = g if sp.grad is None else sp.grad + g
                    loss_f += w * prior[0]
            if densify and meta["means2d"].grad is not None:
                # The loss is a mean over mask pixels; 3DGS's densification threshold assumes a mean
                # over all pixels of the rendered image, so scale the screen-space gradient to that.
                meta["means2d"].grad.mul_(mask_frac)
                # The strategy edits parameters and optimiser state in place (new Parameter objects).
                done = self.strategy.step_post_backward(self.params, self.opts, self.sstate, self.step, meta)
                if any(done.values()):
                    self.densify_log.append({"step": self.step, **done, "n": int(self.params["means"].shape[0])})
            for o in self.opts.values():
                o.step()
                o.zero_grad(set_to_none=True)
            for group in self.groups.values():
                group.step()
            self.step += 1
            flat = plateau is not None and self.step > self.densify_until and plateau.update(loss_f)
            if flat and logged:  # on a logged step, so that the history ends with its PSNR
                self.stopped = self.step < end
                end = self.step
            if self.step % 10 == 0 or self.step == end:
                n = int(self.params["means"].shape[0])
                self.history.append({"step": self.step, "loss": round(loss_f, 5), "psnr": round(psnr, 3), "n": n})
                if hasattr(bar, "set_postfix"):
                    bar.set_postfix(loss=f"{loss_f:.4f}", psnr=f"{psnr:.2f}", n=n)
            if self.step % self.fc.checkpoint_every == 0 or self.step == end:
                self.save_checkpoint()
            if self.stopped:
                break
        seconds = time.perf_counter() - t0
        if self.step == first:  # no step ran: the checkpoint already held the finished fit
            log.info(f"fit: the checkpoint is at step {self.step} of {self.iterations}, nothing left "
                     f"to fit; {self.params['means'].shape[0]} Gaussians")
        else:
            if self.stopped:
                log.info(f"fit: the loss went flat (reconstruct.fit.plateau): stopped at step {self.step} "
                         f"of {self.iterations}")
            log.info(f"fit: {self.step} steps, {self.params['means'].shape[0]} Gaussians, "
                     f"last loss {loss_f:.4f}, batch PSNR {psnr:.2f} dB, {seconds:.1f} s")
        return FitResult(GaussianModel.from_torch(self.model_params()), self.extent, self.step, seconds,
                         self.history, self.densify_log, self.shading_dict(), self.camera_correction(),
                         self.fitted_background())

    def fitted_background(self) -> StaticBackground | None:
        """The static background with the learned colours of the unseen pixels filled in (they count
        as known then: held-out renders are composited over them too)."""
        if self.background is None or self.bg_unseen is None:
            return self.background
        b = self.background
        rgb = np.where(b.valid[..., None], b.rgb, self.bg_unseen.detach()[0].numpy()).astype(np.float32)
        return StaticBackground(rgb, np.ones_like(b.valid), b.n_frames, b.agreement, b.static,
                                learned=~b.valid)

    def camera_correction(self) -> np.ndarray | None:
        """The learned extrinsic correction as a 4x4 float64 array (T_E_C corrected = T_E_C @ it), or None."""
        if self.cam_xi is None:
            return None
        import torch

        with torch.no_grad():
            xi = torch.cat([self.cam_xi[:3], self.cam_xi[3:] * self.extent]).double()
            return se3_exp(xi).numpy()

    def shading_dict(self) -> dict[str, Any] | None:
        """The learned shading as plain numbers (meta.json), or None."""
        if self.shading is None:
            return None
        L = self.shading["light_W"].detach()
        return {"model": self.fc.shading.model, "light_W": (L / L.norm()).tolist(),
                "ambient": float(self.shading["ambient"].detach()), "diffuse": float(self.shading["diffuse"].detach())}
