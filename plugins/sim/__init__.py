"""Built-in plugin module ``sim``: a simulated in-hand world and simulated foundation models.

Everything here is a simulation, named as one, for runs with no robot, camera, GPU or weights,
and with ground truth to measure later stages against:

* camera ``sim``: a D435i-like RGB-D camera rendering a simulated world (:mod:`.camera`);
* arm ``sim``: a UR3-like arm holding one of the library's objects (:mod:`.arm`, :mod:`.objects`);
  camera and arm with the same ``world`` option share one world (:mod:`.scene`);
* segmenter ``sim-sam``, feature extractors ``sim-clip`` and ``sim-dino``: ground-truth labels
  corrupted like the real models err (:mod:`.models`).

Importing this module is cheap: open3d and OpenCV load when a component is built or used.
"""

from __future__ import annotations

from pydantic import Field, field_validator

# by module: a package attribute named `benchmark` would be replaced by the benchmark.py submodule on its import
from gautoao_core import contributions
from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy

from .objects import OBJECT_NAMES
from .scene import HOME_DEG, TCP_OFFSET


class SimCameraOptions(PluginOptions):
    world: str = Field("default", description="Name of the sim world shared with the sim arm (same name = same world).")
    object: str = Field("sunflowers", description=f"Object held by the gripper: one of {', '.join(OBJECT_NAMES)}.")
    width: int = Field(640, ge=16, le=4096, description="Image width, pixels (D435i colour: 640).")
    height: int = Field(480, ge=16, le=4096, description="Image height, pixels (D435i colour: 480).")
    fx: float | None = Field(None, gt=0, description="Focal length x, pixels; null = 615 * width / 640 (a D435i).")
    fy: float | None = Field(None, gt=0, description="Focal length y, pixels; null = fx.")
    cx: float | None = Field(None, description="Principal point x, pixels; null = (width - 1) / 2.")
    cy: float | None = Field(None, description="Principal point y, pixels; null = (height - 1) / 2.")
    T_W_C: list[list[float]] | None = Field(None, description=(
        "Camera pose in the world (4x4, OpenCV axes, metres); null = placed by position/look_at/distance."))
    position: list[float] | None = Field(None, description=(
        "Camera centre in W, metres; null = `distance` in front of the held object (along -y), `elevation_deg` up."))
    look_at: list[float] | None = Field(None, description="Point the camera looks at, W metres; null = the held object's centre at the home pose.")
    distance: float | None = Field(None, gt=0.05, description="Camera distance from look_at, metres; null = fit the object in view.")
    elevation_deg: float = Field(15.0, ge=-80, le=80, description="Camera elevation above the object's horizontal plane, degrees.")
    grasp_offset_mm: list[float] = Field([0.0, 0.0, 0.0], description="Grasp pose p: object shift in E (x, y, z), millimetres.")
    grasp_rpy_deg: list[float] = Field([0.0, 0.0, 0.0], description="Grasp pose p: object rotation in E (roll, pitch, yaw), degrees.")
    clutter: bool = Field(True, description="Put clutter objects (a vase, boxes, books, a cup) on the table.")
    seed: int = Field(0, description="Seed of the sensor noise (frame k uses (seed, k)).")
    noise_strength: float = Field(1.0, ge=0.0, description="Multiplier of every sensor effect below (0 = ideal sensor, range limits stay).")
    depth_noise_at_1m: float = Field(0.004, ge=0, description="Depth noise std at 1 m, metres; std = this * z^2 (1 mm at 0.5 m).")
    depth_min: float = Field(0.2, ge=0, description="Nearest valid depth, metres (D435i: ~0.2).")
    depth_max: float = Field(3.0, gt=0, description="Farthest valid depth, metres.")
    grazing_deg: float = Field(78.0, ge=0, le=90, description="Incidence angle beyond which depth goes missing (ramp of +-5 deg).")
    dark_albedo: float = Field(0.09, ge=0, le=1, description="Surfaces darker than this albedo luminance lose depth ...")
    dark_dropout: float = Field(0.5, ge=0, le=1, description="... with this probability per pixel.")
    specular_threshold: float = Field(0.3, ge=0, description="Specular highlights brighter than this lose depth ...")
    specular_dropout: float = Field(0.8, ge=0, le=1, description="... with this probability per pixel.")
    edge_jump_m: float = Field(0.03, gt=0, description="A depth step larger than this between neighbours is an edge ...")
    edge_dropout: float = Field(0.5, ge=0, le=1, description="... whose pixels lose depth with this probability.")
    speckle_dropout: float = Field(0.002, ge=0, le=1, description="Probability that any pixel loses depth at random.")
    rgb_noise: float = Field(2.0, ge=0, description="Std of Gaussian RGB noise, grey levels (0-255).")
    pixel_filter_px: float = Field(0.5, ge=0, description=(
        "Std (pixels) of the footprint filter textures are averaged over, as a pixel and lens do, so finer detail "
        "fades instead of aliasing; optical, so noise_strength leaves it alone. 0 = point-sampled."))
    supersample: int = Field(3, ge=1, le=7, description=(
        "Rays per pixel along each axis (odd) at label and depth edges, averaged so edge pixels mix both surfaces; "
        "depth and labels from the centre ray. 1 = one ray everywhere (aliased edges)."))

    @field_validator("supersample")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("must be odd (1, 3, 5, 7): the centre ray gives depth and labels")
        return v
    fps: float = Field(30.0, gt=0, description="Frame rate: the simulated clock advances 1/fps per read.")
    clock_offset_s: float = Field(1000.0, description="Offset of the camera clock from the world clock, seconds.")
    serial: str = Field("SIM-D435I-0001", description="Reported serial number.")

    @field_validator("object")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in OBJECT_NAMES:
            raise ValueError(f"unknown simulated object '{v}'; choose one of: {', '.join(OBJECT_NAMES)}")
        return v

    @field_validator("grasp_offset_mm", "grasp_rpy_deg")
    @classmethod
    def _three(cls, v: list[float]) -> list[float]:
        if len(v) != 3:
            raise ValueError("expected three numbers")
        return v


class SimArmOptions(PluginOptions):
    world: str = Field("default", description="Name of the sim world shared with the sim camera.")
    home_deg: list[float] = Field(list(HOME_DEG), description=(
        "Joint angles at connect, degrees (default: tool axis horizontal, object in front of the default camera)."))
    lower_deg: list[float] = Field([-360.0] * 6, description="Lower joint limits, degrees (UR3: -360 each).")
    upper_deg: list[float] = Field([360.0] * 6, description="Upper joint limits, degrees (UR3: +360 each).")
    tcp_offset_m: float = Field(TCP_OFFSET, gt=0, description="Flange to TCP distance along the tool z axis, metres.")
    seed: int = Field(0, description="Seed of the calibration errors (fixed per seed) and of the jitter.")
    noise_strength: float = Field(1.0, ge=0.0, description="Multiplier of every error below (0 = reported pose is the true pose).")
    kinematic_error_mm: float = Field(0.5, ge=0, description="Std of the DH link-length errors of the reported pose, millimetres.")
    kinematic_error_deg: float = Field(0.05, ge=0, description="Std of the joint zero-offset errors of the reported pose, degrees.")
    hand_eye_error_mm: float = Field(2.0, ge=0, description="Translation of the fixed calibration error on the reported pose, mm.")
    hand_eye_error_deg: float = Field(0.3, ge=0, description="Rotation of the fixed calibration error on the reported pose, degrees.")
    jitter_mm: float = Field(0.0, ge=0, description="Std of per-reading position jitter of the reported pose, mm.")
    jitter_deg: float = Field(0.0, ge=0, description="Std of per-reading rotation jitter of the reported pose, degrees.")
    clock_offset_s: float = Field(50.0, description="Offset of the arm clock from the world clock, seconds.")
    serial: str = Field("SIM-UR3-0001", description="Reported serial number.")

    @field_validator("home_deg", "lower_deg", "upper_deg")
    @classmethod
    def _six(cls, v: list[float]) -> list[float]:
        if len(v) != 6:
            raise ValueError("expected six joint values (degrees)")
        return v


class SimSamOptions(PluginOptions):
    seed: int = Field(0, description="Seed of the corruptions (view k uses (seed, k)).")
    strength: float = Field(1.0, ge=0.0, description="Multiplier of every corruption below (0 = ideal masks).")
    boundary_px: float = Field(1.5, ge=0, description=(
        "Amplitude of smooth boundary noise (masks grow or shrink locally), pixels of a 640-pixel-wide image; scaled "
        "with the image width, since SAM segments at a fixed internal resolution."))
    miss_prob: float = Field(0.08, ge=0, le=1, description="Probability that a segment is missed (dropped).")
    merge_prob: float = Field(0.06, ge=0, le=1, description="Probability that a segment is merged with a touching one of similar size (1/4 to 4 times its area).")
    whole_split_prob: float = Field(0.25, ge=0, le=1, description=(
        "Share of views whose whole-level object mask stops at a part boundary (split in two): LangSplat's coarse failure."))
    min_area_px: int = Field(24, ge=1, description="Segments smaller than this many pixels are not reported (not a corruption).")
    subpart_px: int = Field(900, ge=16, description="Parts larger than this are split into pieces of about this many pixels at the subpart level.")
    bg_min_area_frac: float = Field(0.004, ge=0, le=1, description="Background regions smaller than this share of the image are not reported.")
    join_dashes: bool = Field(False, description=(
        "A label's pixels with gaps of at most 2 px between them are one part region: a part under a pixel wide, "
        "labelled in dashes by the centre rays, is reported whole."))


class SimClipOptions(PluginOptions):
    dim: int = Field(512, ge=8, description="Embedding size (OpenCLIP ViT-B/16: 512).")
    seed: int = Field(0, description="Seed of the view-dependent noise and confusions.")
    strength: float = Field(1.0, ge=0.0, description="Multiplier of every corruption below (0 = ideal embeddings).")
    view_noise: float = Field(0.45, ge=0, description="Norm of a random vector added per (view, concept) before normalising.")
    mask_noise: float = Field(0.15, ge=0, description="Norm of a random vector added per mask before normalising.")
    confusion_prob: float = Field(0.08, ge=0, le=1, description="Probability that a mask is encoded as another label present in the view.")
    context_weight: float = Field(0.3, ge=0, description=(
        "A part crop also looks like its object: weight of the object description in a part's embedding (not scaled by strength)."))
    whole_coverage: float = Field(0.6, gt=0, le=1, description=(
        "A mask covering at least this share of the object's visible pixels is encoded as the object (not scaled by strength)."))
    extra_synonyms: list[list[str]] = Field(default_factory=list, description=(
        "More synonym groups for the text embedding, e.g. [[\"blade\", \"cutting edge\"]]."))


class SimDinoOptions(PluginOptions):
    dim: int = Field(384, ge=4, description="Feature size (DINOv2 ViT-S/14: 384).")
    stride: int = Field(14, ge=1, description="Patch stride, pixels (DINOv2: 14; DINO ViT-S/8: 8); output is (H//stride, W//stride, dim).")
    seed: int = Field(0, description="Seed of the noise.")
    strength: float = Field(1.0, ge=0.0, description="Multiplier of every corruption below (0 = clean instance features).")
    texture_weight: float = Field(0.35, ge=0, description="Weight of the local colour statistics (mean, std) projected into the features.")
    noise: float = Field(0.12, ge=0, description="Expected norm of the per-patch Gaussian noise (features of instances have norm ~1).")
    background_variability: float = Field(0.6, ge=0, description=(
        "Std of the per-view log-gain of the background's own structure; large gains let the first principal "
        "component split the background instead of foreground from background."))


def _check_open3d() -> str | None:
    import importlib.util

    if importlib.util.find_spec("open3d") is None:
        return "needs the package 'open3d' (pip install open3d) to ray-cast the scene"
    return None


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="camera", name="sim", options=SimCameraOptions, factory=lazy("gautoao_plugins.sim.camera:SimCamera"), check=_check_open3d,
                      summary="Simulation: D435i-like RGB-D camera rendering a sim world, with ground-truth labels"),
        ComponentSpec(kind="arm", name="sim", options=SimArmOptions, factory=lazy("gautoao_plugins.sim.arm:SimArm"),
                      summary="Simulation: UR3-like arm holding a sim object, with kinematic and hand-eye error"),
        ComponentSpec(kind="segmenter", name="sim-sam", options=SimSamOptions, factory=lazy("gautoao_plugins.sim.models:SimSam"),
                      summary="Simulation of SAM: three-level masks from ground-truth labels, with realistic errors"),
        ComponentSpec(kind="feature_extractor", name="sim-clip", options=SimClipOptions, factory=lazy("gautoao_plugins.sim.models:SimClip"),
                      summary="Simulation of CLIP: hashed text embeddings, per-mask embeddings from labels, noisy"),
        ComponentSpec(kind="feature_extractor", name="sim-dino", options=SimDinoOptions, factory=lazy("gautoao_plugins.sim.models:SimDino"),
                      summary="Simulation of DINO: dense instance-grouping features from labels, noisy"),
    ]


@hookimpl
def gautoao_worlds():
    from .world import world

    return [world()]


@hookimpl
def gautoao_commands():
    return [contributions.benchmark("sim", "sim world speed: one RGB-D + labels frame, the demo capture", "gautoao_plugins.sim.benchmark:run")]
