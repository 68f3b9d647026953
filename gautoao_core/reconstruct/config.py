"""Options of the reconstruct stage (each default documented next to its field)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ..components import SplatterRef


class PoseConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    refine: Literal["none", "icp"] = Field("none", description=(
        "Pose refinement after T_E_C = inv(T_W_E) @ T_W_C: 'icp' registers each frame's masked depth to the "
        "fused model of the other frames (open3d point-to-plane) and reports the correction per frame."))
    icp_max_distance_m: float = Field(0.01, gt=0, description="ICP correspondence distance (metres).")
    icp_rounds: int = Field(2, ge=1, description="Refinement rounds (each re-fuses the model with the corrected poses).")
    icp_max_correction_m: float = Field(0.03, gt=0, description=(
        "A correction larger than this (metres) is treated as a failed registration and discarded."))
    optimise_extrinsic: bool = Field(True, description=(
        "Optimise one correction of the camera extrinsic (6 DoF, shared by all frames) jointly with the "
        "Gaussians: a hand-eye calibration error shifts every T_E_C the same way in the camera frame. The "
        "correction is saved (scene meta.json camera_correction) and applied to every view rendered later, "
        "held-out ones included."))
    extrinsic_lr: float = Field(1e-3, gt=0, description=(
        "Adam step of the extrinsic correction (radians; translation in units of the object's extent)."))
    extrinsic_from: int = Field(100, ge=0, description="First fit step that optimises the extrinsic (the Gaussians settle first).")


class FitConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    downscale: int = Field(1, ge=1, description="Fit at image size / downscale (2 halves each side).")
    init_max_points: int = Field(12000, ge=100, description=(
        "Initial Gaussians: the fused depth cloud is voxel-downsampled with the smallest voxel that keeps at "
        "most this many points."))
    sh_degree: int = Field(1, ge=0, le=2, description=(
        "Degree of the view-dependent colour (spherical harmonics; 0 = one colour per Gaussian). The light is "
        "fixed in W while the object turns, so shading changes with the view; degree 1 models most of it."))
    shading: Literal["none", "lambert", "phong"] = Field("phong", description=(
        "Shading under one light fixed in W: the object turns under it, so its shading changes with the frame. "
        "'lambert': learned light direction, ambient and diffuse terms, a normal per Gaussian (initialised from "
        "the depth cloud); 'phong': lambert plus a white Blinn-Phong highlight with a learned strength and "
        "shininess per Gaussian (metal, glaze, anodised parts). Needs T_W_C (arm captures); 'none' for scenes "
        "whose light moves with E."))
    lr_normals: float = Field(5e-3, gt=0, description="Adam step of the per-Gaussian normals (shading 'lambert', 'phong').")
    lr_specular: float = Field(5e-2, gt=0, description="Adam step of the per-Gaussian highlight strength and shininess (shading 'phong').")
    specular_smoothness: float = Field(0.1, ge=0, description=(
        "shading 'phong': weight of a prior that each Gaussian's highlight (logit strength, log shininess) "
        "match those of its specular_neighbours nearest Gaussians. A surface's highlight is a property of "
        "its material, shared by its neighbours, but any one Gaussian sees a highlight in few views: fitted "
        "alone, the strengths scatter (sim demo gripper, 10-90 %: 0.005 to 0.85; true 0.4) and petals that have none grow "
        "narrow highlights that explain one training view each. With the prior the gripper's strength is 0.45 "
        "and the petals' 0.02. Held-out PSNR 24.9 -> 25.8 dB (sim sunflowers), 25.5 -> 27.1 (mug), 26.0 -> 27.0 "
        "(hammer); docs/results.md. 0 = off."))
    specular_neighbours: int = Field(8, ge=1, le=32, description=(
        "Nearest Gaussians (in E) each Gaussian's highlight is compared with by specular_smoothness; the "
        "neighbourhoods are recomputed every 50 steps and whenever the model grows or shrinks."))
    lr_shading: float = Field(1e-2, gt=0, description="Adam step of the light direction, ambient and diffuse terms.")
    init_opacity: float = Field(0.5, gt=0, lt=1, description="Initial opacity of every Gaussian.")
    lr_means: float = Field(1.6e-4, gt=0, description="Adam step of the means, times the object's extent (3DGS default); decays 100x over the fit.")
    lr_scales: float = Field(4e-2, gt=0, description=(
        "Adam step of the log-scales: 8x the 3DGS default 5e-3, which is made for 30k steps; in 1200 the "
        "scales of the split and cloned Gaussians lag behind (sim demo held out: 5e-3 27.4 dB, 1e-2 27.8, "
        "2e-2 28.1, 4e-2 28.3, 8e-2 27.8)."))
    lr_quats: float = Field(1e-3, gt=0, description="Adam step of the quaternions (3DGS default).")
    lr_opacities: float = Field(5e-2, gt=0, description="Adam step of the logit-opacities (3DGS default).")
    lr_colors: float = Field(1e-2, gt=0, description="Adam step of the SH0 colours (4x the 3DGS default: short fits).")
    crop: bool = Field(True, description=(
        "Render only a box around each view's mask (grown by crop_margin): the held object covers a small part "
        "of the image, so this saves most of the cost; pixels outside the box are far from the object."))
    crop_margin: float = Field(0.25, ge=0, description="Growth of the crop box, as a fraction of the mask box size (+8 px).")
    lr_sh: float = Field(2.5e-3, gt=0, description=(
        "Adam step of the higher-order SH coefficients (3DGS uses colour lr / 20; larger here because the shading "
        "of a turning object changes a lot between views)."))
    fused_cpu: bool = Field(True, description=(
        "On the CPU, compute the image loss (L1, SSIM, depth, alpha; gautoao_core.reconstruct.losses) and the "
        "per-Gaussian colour model with the extrinsic correction's move (gautoao_core.reconstruct.appearance) in numba "
        "with hand-written gradients; false: torch ops and autograd, as on a GPU. Same results up to float "
        "rounding; on the 2-core VM the torch versions made each fit step about 1.5x as long."))
    ssim_weight: float = Field(0.2, ge=0, le=1, description="Loss = (1-w) L1 + w (1-SSIM) on masked pixels (3DGS: 0.2).")
    depth_weight: float = Field(0.2, ge=0, description="Weight of the depth L1 on masked pixels with valid depth (depth in units of the object extent).")
    alpha_weight: float = Field(0.2, ge=0, description="Weight of |alpha - mask|: pushes pixels outside the mask to transparency.")
    background: Literal["static", "black"] = Field("static", description=(
        "What the renders are composited over in the loss. 'static': the camera does not move, so the scene "
        "behind the object is the same in every frame; it is estimated per pixel (median over the frames in "
        "which the mask grown by background_clearance_px leaves the pixel clear) and the loss also covers a band "
        "of background_band_px around the mask, so edge pixels that mix object and background are explained "
        "instead of fought. "
        "Pixels the object covers in most frames, or whose clear frames disagree (a camera that moved), have no "
        "estimate (see background_learn_unseen); a capture whose pixels mostly disagree falls back to 'black' (see "
        "background_min_agreement). 'black': renders over black, compared on mask pixels only (captures whose "
        "camera moved, e.g. converted moving-camera data sets such as the APC frames)."))
    background_band_px: int = Field(2, ge=0, le=16, description=(
        "Width of the band around each mask that the loss compares with background 'static' (pixels at fit "
        "resolution); the alpha loss leaves the band alone."))
    background_clearance_px: int = Field(1, ge=0, le=32, description=(
        "background 'static': a frame counts towards a pixel's background estimate when the frame's mask, grown by "
        "this many pixels (fit resolution), leaves the pixel clear. A pixel touching the mask mixes in light of "
        "the object's edge; one pixel of clearance keeps it out on the sim camera, and each pixel more leaves "
        "more of the scene just around the object, which the edge pixels need, unknown. The earlier rule "
        "(background_band_px + 2 = 4) knew the background behind 58 % of the held-out rim pixels of the sim "
        "demo, 1 behind 93 %: held-out PSNR 24.3 -> 24.9 dB (sunflowers), 25.35 -> 25.52 (mug), 25.96 -> 26.00 "
        "(hammer); with a 1 deg / 3 mm hand-eye error 24.3 -> 24.9 dB, but with 2.5 deg / 4.5 mm 17.3 -> 16.4 dB "
        "(the band then lifts the alpha loss that the extrinsic correction follows: recalibrate such a rig). Raise "
        "it for a camera with a blurrier edge or masks looser than a pixel."))
    background_min_frames: int = Field(3, ge=1, description=(
        "background 'static': a pixel's background is the median of the frames in which it is clear of the "
        "object; it is estimated when at least this many frames are. The pixels just around the object are "
        "covered in most frames, and they are the ones whose edge pixels need a background (the earlier rule, a "
        "quarter of the frames, left 8 % of the sim demo frame unknown and cost 0.3 dB of held-out PSNR)."))
    background_min_agreement: float = Field(0.8, ge=0, le=1, description=(
        "background 'static': whether the camera stood still is decided for the capture as a whole. Of the pixels "
        "clear of the object in enough frames, at least this fraction must look the same in those frames; "
        "otherwise the camera moved, no background is used (as with 'black') and the log says so. A static "
        "camera agrees almost everywhere (simulated captures: 100 %); the moving-camera APC frames: 52 %."))
    background_learn_unseen: bool = Field(False, description=(
        "background 'static': the pixels without an estimate (covered by the object in nearly every frame, e.g. "
        "around the gripper and the wrist axis) get a background colour of their own, optimised with the "
        "Gaussians; it is the same in every frame (the camera does not move), so it can only take what the "
        "frames share: the scene behind their edge pixels, not the turning object. The band around the mask "
        "then covers them too. Sim demo, measured with a background_clearance_px of 4: held-out PSNR 24.3 -> "
        "24.6 dB, but the bare renders over black 23.2 -> 22.3 dB, it takes over part of what the extrinsic correction fixes, and it cost the part queries 1.2 mIoU "
        "points on the development scenes (docs/results.md), hence off. false: those pixels are composited over "
        "black and left out of the band."))
    lr_background: float = Field(1e-2, gt=0, description="Adam step of the learned unseen-background colours.")
    densify_from: int = Field(100, ge=0, description="First step of densification.")
    densify_until_frac: float = Field(0.75, ge=0, le=1, description="Densification stops at this fraction of the iterations.")
    densify_every: int = Field(100, ge=1, description="Steps between densification rounds.")
    densify_grad: float = Field(2e-4, gt=0, description="Mean view-space gradient (NDC units, as 3DGS) above which a Gaussian is cloned or split.")
    dense_frac: float = Field(0.01, gt=0, description="A Gaussian larger than this fraction of the extent is split, smaller ones are cloned.")
    prune_opacity: float = Field(0.01, gt=0, lt=1, description="Gaussians whose opacity falls below this are pruned.")
    max_gaussians: int = Field(100_000, ge=100, description="Densification never grows the model beyond this many Gaussians.")
    torch_threads: int = Field(1, ge=0, description=(
        "torch intra-op threads during fitting and lifting (0 = torch's default). 1 is fastest with the cpu "
        "splatter, whose numba kernels use the cores; raise it for the gsplat backend."))
    checkpoint_every: int = Field(200, ge=1, description="Steps between checkpoints (RUN/scene/ckpt.pt, used by --resume).")


class LiftConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["learning-free", "langsplat", "both", "none"] = Field("learning-free", description=(
        "Feature lifting: 'learning-free' = blending-weight average of the 2D features over all views (one "
        "render per view per feature set); 'langsplat' = the optimisation-based baseline (autoencoder to 3-d, "
        "latent per Gaussian trained through the rasteriser); 'both'; 'none'."))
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
        "Optimisation steps of the RGB-D fit (1200: about 60 s for the demo capture on 2 cores with the cpu "
        "splatter; 600 gave 1 dB less held-out PSNR, 3000 gave 0.35 dB more)."))
    poses: PoseConfig = Field(default_factory=PoseConfig, description="Camera poses in E and their refinement.")
    fit: FitConfig = Field(default_factory=FitConfig, description="Initialisation, losses, densification.")
    lift: LiftConfig = Field(default_factory=LiftConfig, description="Feature lifting and storage.")
