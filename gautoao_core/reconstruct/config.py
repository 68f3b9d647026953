"""Options of the reconstruct stage (each default documented next to its field)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..components import SplatterRef
from ..renamed import refuse_moved
from ..splat.strategy import DensifyOptions


class IcpOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")

    max_distance_m: float = Field(0.01, gt=0, description="ICP correspondence distance (metres).")
    rounds: int = Field(2, ge=1, description="Refinement rounds (each re-fuses the model with the corrected poses).")
    max_correction_m: float = Field(0.03, gt=0, description=(
        "A correction larger than this (metres) is treated as a failed registration and discarded."))


class ExtrinsicOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")

    optimise: bool = Field(True, description=(
        "Learn one 6-DoF correction of the camera extrinsic, shared by all frames, with the Gaussians (a hand-eye "
        "error); saved in meta.json camera_correction and applied to every later view."))
    lr: float = Field(1e-3, gt=0, description=(
        "Adam step of the extrinsic correction (radians; translation in units of the object's extent)."))
    from_step: int = Field(100, ge=0, description="First fit step that optimises the extrinsic (the Gaussians settle first).")


#: Flat keys of reconstruct.poses that moved into its sections: old key -> new path under reconstruct.poses.
RENAMED_POSE_KEYS = {"icp_max_distance_m": "icp.max_distance_m", "icp_rounds": "icp.rounds",
                     "icp_max_correction_m": "icp.max_correction_m", "optimise_extrinsic": "extrinsic.optimise",
                     "extrinsic_lr": "extrinsic.lr", "extrinsic_from": "extrinsic.from_step"}


class PoseConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    refine: Literal["none", "icp"] = Field("none", description=(
        "Pose refinement after T_E_C = inv(T_W_E) @ T_W_C: 'icp' registers each frame's masked depth to the "
        "fused model of the other frames (open3d point-to-plane) and reports the correction per frame."))
    icp: IcpOptions = Field(default_factory=IcpOptions, description="The ICP refinement (refine: icp).")
    extrinsic: ExtrinsicOptions = Field(default_factory=ExtrinsicOptions, description=(
        "The learned correction of the camera extrinsic."))

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data: Any) -> Any:
        """Flat keys of the earlier layout fail with the key to set instead (a ConfigError: exit 2)."""
        return refuse_moved(data, "reconstruct.poses", RENAMED_POSE_KEYS)


#: Flat keys of reconstruct.fit that moved into its sections: old key -> new path under reconstruct.fit.
RENAMED_FIT_KEYS = {
    **{k: f"optim.{k}" for k in ("lr_means", "lr_scales", "lr_quats", "lr_opacities", "lr_colors", "lr_sh")},
    **{k: f"loss.{k}" for k in ("ssim_weight", "depth_weight", "alpha_weight")},
    "lr_shading": "shading.lr", "lr_normals": "shading.lr_normals", "lr_specular": "shading.lr_specular",
    "specular_smoothness": "shading.specular_smoothness", "specular_neighbours": "shading.specular_neighbours",
    **{f"background_{k}": f"background.{k}" for k in ("band_px", "clearance_px", "min_frames", "min_agreement",
                                                      "learn_unseen")},
    "lr_background": "background.lr",
    "densify_from": "densify.refine_start_iter", "densify_until_frac": "densify.stop_frac",
    "densify_every": "densify.refine_every", "densify_grad": "densify.grow_grad2d", "dense_frac": "densify.grow_scale3d",
    "prune_opacity": "densify.prune_opa", "max_gaussians": "densify.max_gaussians",
}
#: Flat keys of reconstruct.fit that became sections: key -> the section's option that takes the old value.
SECTION_KEYS = {"shading": "model", "background": "mode"}


class FitOptimConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    lr_means: float = Field(1.6e-4, gt=0, description=(
        "Adam step of the means, in units of the object's extent (3DGS default); decays 100x over the fit."))
    lr_scales: float = Field(4e-2, gt=0, description=(
        "Adam step of the log-scales (8x the 3DGS default, which is made for 30k steps)."))
    lr_quats: float = Field(1e-3, gt=0, description="Adam step of the quaternions (3DGS default).")
    lr_opacities: float = Field(5e-2, gt=0, description="Adam step of the logit-opacities (3DGS default).")
    lr_colors: float = Field(1e-2, gt=0, description="Adam step of the SH0 colours (4x the 3DGS default: short fits).")
    lr_sh: float = Field(2.5e-3, gt=0, description=(
        "Adam step of the higher-order SH coefficients (3DGS: colour step / 20; larger here, as a turning "
        "object's shading changes a lot between views)."))


class FitLossConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    ssim_weight: float = Field(0.2, ge=0, le=1, description=(
        "Photometric loss = (1-w) L1 + w (1-SSIM) on the compared pixels (3DGS: 0.2)."))
    depth_weight: float = Field(0.2, ge=0, description=(
        "Weight of the depth L1 on masked pixels with valid depth (depth in units of the object's extent)."))
    alpha_weight: float = Field(0.2, ge=0, description=(
        "Weight of |alpha - mask| outside the background band: pushes pixels outside the mask to transparency."))


class FitShadingConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    model: Literal["none", "lambert", "phong"] = Field("phong", description=(
        "Light fixed in W (needs T_W_C): 'lambert' learns its direction, ambient, diffuse and a normal per "
        "Gaussian; 'phong' adds a white highlight per Gaussian; 'none' = light moving with E."))
    lr: float = Field(1e-2, gt=0, description="Adam step of the light direction, ambient and diffuse terms.")
    lr_normals: float = Field(5e-3, gt=0, description="Adam step of the per-Gaussian normals.")
    lr_specular: float = Field(5e-2, gt=0, description=(
        "Adam step of the per-Gaussian highlight (logit strength, log shininess; model 'phong')."))
    specular_smoothness: float = Field(0.1, ge=0, description=(
        "Weight of a prior that each Gaussian's highlight match those of its specular_neighbours nearest "
        "Gaussians (a highlight belongs to the material, shared by neighbours); 0 = off."))
    specular_neighbours: int = Field(8, ge=1, le=32, description=(
        "Nearest Gaussians (in E) each highlight is compared with; recomputed every 50 steps and whenever the "
        "number of Gaussians changes."))


class FitBackgroundConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["static", "black"] = Field("static", description=(
        "What renders are composited over in the loss: 'static' = the scene behind the object, estimated per pixel "
        "from the frames, with a band around the mask compared too; 'black' = black, mask pixels only."))
    band_px: int = Field(2, ge=0, le=16, description=(
        "Width of the band around each mask that mode 'static' compares (pixels at fit resolution); the alpha "
        "loss leaves the band alone."))
    clearance_px: int = Field(1, ge=0, le=32, description=(
        "A frame counts towards a pixel's background when its mask, grown by this many pixels (fit resolution), "
        "leaves the pixel clear."))
    min_frames: int = Field(3, ge=1, description=(
        "A pixel's background (the median of its clear frames) is estimated when at least this many frames are clear."))
    min_agreement: float = Field(0.8, ge=0, le=1, description=(
        "Fraction of the clear pixels whose frames must agree for the camera to count as still; below it the fit "
        "runs as mode 'black' and logs why."))
    learn_unseen: bool = Field(False, description=(
        "Learn a colour, shared by all frames, for each pixel without an estimate; false: those pixels are "
        "composited over black and left out of the band."))
    lr: float = Field(1e-2, gt=0, description="Adam step of the learned unseen-background colours (learn_unseen).")


class FitDensifyConfig(DensifyOptions):
    """The density control's options (:class:`~gautoao_core.splat.strategy.DensifyOptions`) with the
    fit's defaults, plus when it stops and how many Gaussians it may make."""

    prune_opa: float = Field(0.01, gt=0, lt=1, description="Prune Gaussians whose opacity is below this.")
    refine_start_iter: int = Field(100, ge=0, description="First fit step that densifies.")
    # None is the fit's own default: the stop follows the iterations (stop_frac)
    refine_stop_iter: int | None = Field(None, ge=0, description=(  # type: ignore[assignment]
        "No densification from this step on; null: stop_frac x the fit's iterations."))
    reset_every: int = Field(10 ** 9, ge=1, description=(
        "Steps between opacity resets (and the step from which prune_scale3d applies); the default never comes."))
    stop_frac: float = Field(0.75, ge=0, le=1, description=(
        "With refine_stop_iter null, densification stops at this fraction of the fit's iterations."))
    max_gaussians: int = Field(100_000, ge=100, description="Densification never grows the model beyond this many Gaussians.")

    def stop_step(self, iterations: int) -> int:
        """The first step without densification in a fit of ``iterations`` steps."""
        return int(self.stop_frac * iterations) if self.refine_stop_iter is None else int(self.refine_stop_iter)

    def strategy_options(self, iterations: int) -> DensifyOptions:
        """The options :class:`~gautoao_core.splat.strategy.DensifyStrategy` takes, for a fit of ``iterations`` steps."""
        own = {"refine_stop_iter", "stop_frac", "max_gaussians"}
        return DensifyOptions(**self.model_dump(exclude=own), refine_stop_iter=self.stop_step(iterations))


class FitPlateauConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    window: int = Field(0, ge=0, description=(
        "Stop the fit once densification is over and the mean loss of the last window steps is less than min_gain "
        "below the window before's (a window covers every view); 0 = run every step."))
    min_gain: float = Field(0.002, ge=0, lt=1, description="Relative fall of the windowed loss below which the fit stops.")


class FitCoarseConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    factor: int = Field(1, ge=1, le=8, description=(
        "Coarse-to-fine: the first frac of the steps fit the views at 1/factor of their size (block-averaged "
        "targets, scaled intrinsics); 1 = every step at full size."))
    frac: float = Field(0.5, ge=0, le=1, description="Share of the fit's steps, from the first, at the coarse size.")

    def coarse_until(self, iterations: int) -> int:
        """The first step at full size in a fit of ``iterations`` steps."""
        return int(self.frac * iterations) if self.factor > 1 else 0


class FitConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    downscale: int = Field(1, ge=1, description="Fit at image size / downscale (2 halves each side).")
    init_max_points: int = Field(12000, ge=100, description=(
        "Initial Gaussians: the fused depth cloud is voxel-downsampled with the smallest voxel that keeps at "
        "most this many points."))
    init_thin: bool = Field(False, description=(
        "Also start Gaussians on the masks' structures under 3 px wide (a needle, an antenna), which the depth "
        "fusion's 1 px erosion deletes; kept where the other views' masks agree."))
    init_opacity: float = Field(0.5, gt=0, lt=1, description="Initial opacity of every Gaussian.")
    sh_degree: int = Field(1, ge=0, le=2, description=(
        "Degree of the view-dependent colour (spherical harmonics; 0 = one colour per Gaussian)."))
    crop: bool = Field(True, description=(
        "Render only a box around each view's mask (grown by crop_margin): the held object covers a small part "
        "of the image, so this saves most of the cost."))
    crop_margin: float = Field(0.25, ge=0, description="Growth of the crop box, as a fraction of the mask box size (+8 px).")
    fused_cpu: bool = Field(True, description=(
        "On the CPU, compute the image loss and the colour model in numba with hand-written gradients; false: "
        "torch ops and autograd (the reference, as on a GPU). Same results up to float rounding."))
    torch_threads: int = Field(1, ge=0, description=(
        "torch intra-op threads during fitting and lifting (0 = torch's default); 1 suits the cpu splatter, "
        "whose numba kernels use the cores."))
    checkpoint_every: int = Field(200, ge=1, description="Steps between checkpoints (RUN/scene/ckpt.pt, used by --resume).")
    optim: FitOptimConfig = Field(default_factory=FitOptimConfig, description="Adam steps of the Gaussians.")
    loss: FitLossConfig = Field(default_factory=FitLossConfig, description="Weights of the image loss terms.")
    shading: FitShadingConfig = Field(default_factory=FitShadingConfig, description="The light fixed in W.")
    background: FitBackgroundConfig = Field(default_factory=FitBackgroundConfig, description=(
        "What the renders are composited over in the loss."))
    densify: FitDensifyConfig = Field(default_factory=FitDensifyConfig, description="Densification and pruning.")
    plateau: FitPlateauConfig = Field(default_factory=FitPlateauConfig, description="Stopping early on a flat loss.")
    coarse: FitCoarseConfig = Field(default_factory=FitCoarseConfig, description="Coarse-to-fine resolution over the steps.")

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data: Any) -> Any:
        """Flat keys of the earlier layout fail with the key to set instead (a ConfigError: exit 2)."""
        return refuse_moved(data, "reconstruct.fit", RENAMED_FIT_KEYS, SECTION_KEYS)


class LiftConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["learning-free", "langsplat", "both", "none"] = Field("learning-free", description=(
        "Feature lifting: 'learning-free' = blending-weight average of the 2D features over all views; "
        "'langsplat' = the optimised baseline (autoencoder + latent per Gaussian); 'both'; 'none'."))
    storage: Literal["fp16", "pca"] = Field("fp16", description=(
        "How lifted features are stored: 'fp16' full vectors, or 'pca' (fp16 coefficients + basis)."))
    pca_dim: int = Field(64, ge=1, description="Components kept per feature set with storage 'pca'.")
    ae_iterations: int = Field(1500, ge=1, description="LangSplat autoencoder steps (batches of 4096 pixel features).")
    latent_iterations: int = Field(300, ge=1, description="LangSplat latent-field steps per CLIP level.")
    latent_lr: float = Field(2.5e-2, gt=0, description="Adam step of the LangSplat per-Gaussian latents.")


class ReconstructConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    splatter: SplatterRef = Field(default_factory=lambda: SplatterRef(plugin="cpu"),
                                  description="Gaussian rasteriser backend (cpu, torch-ref, gsplat).")
    iterations: int = Field(1200, ge=1, description=(
        "Optimisation steps of the RGB-D fit (the fit's cost grows with them; docs/results.md)."))
    poses: PoseConfig = Field(default_factory=PoseConfig, description="Camera poses in E and their refinement.")
    fit: FitConfig = Field(default_factory=FitConfig, description="Initialisation, losses, densification.")
    lift: LiftConfig = Field(default_factory=LiftConfig, description="Feature lifting and storage.")
