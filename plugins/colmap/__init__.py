"""Built-in pose estimator ``colmap`` (kind ``pose_estimator``): camera poses from the images of a
capture that has no arm poses, by structure from motion with pycolmap (``pip install 'gautoao[colmap]'``).

Steps (:mod:`.estimator`): SIFT features only inside the object mask (the capture's ``masks/``,
else the pixels with valid depth; eroded a little so that no feature straddles the silhouette),
because the static background moves relative to the held object and would otherwise drive the
reconstruction; exhaustive or sequential matching with geometric verification; incremental
mapping with the capture's intrinsics held fixed; metric scale from the depth maps (median ratio
of measured depth to SfM depth at the sparse points' observations); camera-to-object transforms
in OpenCV axes.

The object frame is the SfM frame, not the end-effector frame E (no arm poses exist): its axes
are those of the first registered camera and its origin is the median of the sparse points (the
object's middle). Usage::

    est = load_registry().create("pose_estimator", "colmap", {"matcher": "sequential"})
    result = est.estimate(read_capture(path, require_poses=False))
    result.T_E_C, result.registered, result.report
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Literal

from pydantic import Field

# by module: a package attribute named `benchmark` would be replaced by the benchmark.py submodule on its import
from gautoao_core import contributions
from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec, PluginOptions, lazy


class ColmapOptions(PluginOptions):
    matcher: Literal["exhaustive", "sequential"] = Field("exhaustive", description=(
        "Image pairs to match: 'exhaustive' = every pair (best for up to ~200 frames); 'sequential' = each "
        "frame with the next `sequential_overlap` frames in capture order (long turntable-like captures)."))
    sequential_overlap: int = Field(10, ge=1, description="Frames after each frame that 'sequential' matching pairs it with.")
    max_features: int = Field(4096, ge=64, description="SIFT features kept per image (inside the mask).")
    peak_threshold: float = Field(0.004, gt=0, description=(
        "SIFT difference-of-Gaussians peak threshold (COLMAP's default is 0.0067); lower finds more features on "
        "the small, low-contrast region a held object covers."))
    mask_source: Literal["auto", "masks", "depth"] = Field("auto", description=(
        "Where features may be extracted: 'masks' = the capture's masks/ (object + gripper), 'depth' = pixels with "
        "valid depth (closer than `max_depth_m`), 'auto' = masks when every frame has one, else depth."))
    max_depth_m: float | None = Field(None, gt=0, description=(
        "With the depth mask, pixels farther than this (metres) are background too; null = any valid depth."))
    mask_erode_px: int = Field(3, ge=0, description=(
        "Erosion of the mask (pixels) so that no feature's support crosses the silhouette into the background."))
    refine_intrinsics: bool = Field(False, description=(
        "Let bundle adjustment refine focal length and distortion; off keeps the capture's calibrated intrinsics."))
    min_registered_fraction: float = Field(0.8, ge=0, le=1, description=(
        "Fewer registered frames than this fraction of the capture is a PoseEstimationError, whatever "
        "`on_unregistered` says."))
    on_unregistered: Literal["error", "drop"] = Field("error", description=(
        "A frame that does not register: 'error' = PoseEstimationError naming the frames; 'drop' = leave it out "
        "(its row is NaN, registered false) with a warning in the report."))
    min_scale_samples: int = Field(20, ge=1, description=(
        "Fewest sparse-point observations with valid, smooth depth needed to set the metric scale."))
    num_threads: int = Field(-1, description="Threads for extraction, matching and mapping (-1 = all cores).")
    seed: int = Field(0, ge=0, description="Random seed of the mapper's RANSAC and pair choice (reproducible poses).")
    isolate: bool = Field(True, description=(
        "Run COLMAP in a child process (about 2 s to start): a COLMAP abort becomes an error instead of ending the "
        "caller, and pycolmap's bundled libraries stay out of the caller's process."))
    scratch_dir: Path | None = Field(None, description=(
        "Folder for COLMAP's database, masks and sparse model; null = a temporary folder removed afterwards. "
        "A path keeps them for inspection (it must be empty or absent)."))


def _check() -> str | None:
    try:
        found = importlib.util.find_spec("pycolmap") is not None
    except (ImportError, ValueError):
        found = False
    return None if found else "pycolmap is not installed: pip install 'gautoao[colmap]'"


@hookimpl
def gautoao_components():
    return [ComponentSpec(kind="pose_estimator", name="colmap", options=ColmapOptions, factory=lazy("gautoao_plugins.colmap.estimator:ColmapPoseEstimator"),
                          summary="camera poses from the images (pycolmap SfM inside the object mask, scale from depth)",
                          check=_check)]


@hookimpl
def gautoao_commands():
    return [contributions.benchmark("poses", "colmap pose estimation against known poses (rendered scene, the real APC scene)",
                      "gautoao_plugins.colmap.benchmark:run")]
