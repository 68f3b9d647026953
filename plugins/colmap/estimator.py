"""The ``colmap`` pose estimator: pycolmap SfM inside the object mask, metric scale from depth.

COLMAP runs in a child process by default (option ``isolate``): a COLMAP abort (its CHECK
failures end the process) then becomes a PoseEstimationError, and the libraries pycolmap bundles
(an old TBB, which makes numba disable its TBB threading layer with a warning) never enter the
caller's process.

Pixel conventions: captures put the centre of pixel (u, v) at (u, v) (docs/capture-format.md);
COLMAP puts it at (u + 0.5, v + 0.5). The principal point handed to COLMAP is therefore shifted by
half a pixel, and COLMAP keypoints are shifted back before depth is looked up.
"""

from __future__ import annotations

import importlib.util
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gautoao_core.capture import Capture, atomic_write_png
from gautoao_core.errors import GautoaoError, MissingDependencyError, PoseEstimationError
from gautoao_core.geometry import invert, make_T
from gautoao_core.interfaces import PoseEstimate, PoseEstimator

from . import ColmapOptions

#: Depth window (pixels either side) that must be valid and smooth around an observation used for scale.
_SCALE_WINDOW = 1
#: Largest relative depth spread inside that window (beyond it the point sits on a depth edge).
_SCALE_SMOOTH_REL = 0.02


def _import_pycolmap() -> Any:
    try:
        import pycolmap
    except ImportError:
        raise MissingDependencyError("pycolmap", "colmap", "the colmap pose estimator") from None
    return pycolmap


def _pycolmap_version() -> str:
    """The installed pycolmap version (without importing it); MissingDependencyError if absent."""
    import importlib.metadata as md

    try:
        found = importlib.util.find_spec("pycolmap") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise MissingDependencyError("pycolmap", "colmap", "the colmap pose estimator")
    try:
        return md.version("pycolmap")
    except md.PackageNotFoundError:
        return "unknown"


def _run_isolated(options: dict[str, Any], capture: Capture, idx: list[int]) -> PoseEstimate:
    """Child-process entry: the same estimation, in-process there."""
    opts = ColmapOptions.model_validate({**options, "isolate": False})
    try:
        return ColmapPoseEstimator(opts).estimate(capture, idx)
    except MissingDependencyError as exc:  # its custom __init__ does not survive pickling
        raise PoseEstimationError(str(exc)) from None


class ColmapPoseEstimator(PoseEstimator):
    """See the package docstring; ``options`` is a :class:`ColmapOptions`."""

    def __init__(self, options: ColmapOptions) -> None:
        self.options = options
        self._version = _pycolmap_version()

    def identity(self) -> str:
        return f"colmap:{self._version}:{self.options.model_dump_json(exclude={'isolate', 'num_threads', 'scratch_dir'})}"

    # ------------------------------------------------------------------ main entry
    def estimate(self, capture: Capture, indices: Sequence[int] | None = None) -> PoseEstimate:
        o = self.options
        idx = list(range(len(capture.frames))) if indices is None else [int(i) for i in indices]
        if len(idx) < 2:
            raise PoseEstimationError(f"{capture.root}: structure from motion needs at least 2 frames, got {len(idx)}")
        if o.isolate:
            return self._estimate_in_child(capture, idx)
        if o.scratch_dir is not None:
            work = Path(o.scratch_dir)
            if work.exists() and any(work.iterdir()):
                raise GautoaoError(f"colmap scratch_dir {work} is not empty; give an empty or new folder")
            work.mkdir(parents=True, exist_ok=True)
        else:
            work = Path(tempfile.mkdtemp(prefix="gautoao-colmap-"))
        try:
            return self._estimate(capture, idx, work)
        finally:
            if o.scratch_dir is None:
                shutil.rmtree(work, ignore_errors=True)

    def _estimate_in_child(self, capture: Capture, idx: list[int]) -> PoseEstimate:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        from concurrent.futures.process import BrokenProcessPool

        # spawn, not fork: a forked child would inherit the caller's threads (torch, numba) mid-state
        with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as pool:
            future = pool.submit(_run_isolated, self.options.model_dump(), capture, idx)
            try:
                return future.result()
            except BrokenProcessPool:
                raise PoseEstimationError(
                    f"{capture.root}: COLMAP ended its process (a failed internal check; its log above says which). "
                    "Run with --debug or isolate: false to see it in-process") from None

    def _estimate(self, cap: Capture, idx: list[int], work: Path) -> PoseEstimate:
        pc = _import_pycolmap()
        o = self.options
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        names = [_rel_name(cap, i) for i in idx]
        if len(set(names)) != len(names):
            raise PoseEstimationError(f"{cap.root}: two frames share an image file; each frame needs its own image")
        mask_source = self._write_masks(cap, idx, names, work / "masks")
        timings["masks"] = time.perf_counter() - t0

        db = work / "database.db"
        k = cap.intrinsics
        reader = pc.ImageReaderOptions()
        # COLMAP pixel centres are at +0.5 (module docstring); the capture's calibration is used as is.
        if any(k.distortion):
            reader.camera_model = "OPENCV"
            params = [k.fx, k.fy, k.cx + 0.5, k.cy + 0.5, *k.distortion]
        else:
            reader.camera_model = "PINHOLE"
            params = [k.fx, k.fy, k.cx + 0.5, k.cy + 0.5]
        reader.camera_params = ",".join(f"{p:.10g}" for p in params)
        reader.mask_path = str(work / "masks")
        extraction = pc.FeatureExtractionOptions()
        extraction.num_threads = o.num_threads
        extraction.sift.max_num_features = o.max_features
        extraction.sift.peak_threshold = o.peak_threshold
        t = time.perf_counter()
        with _quiet(pc):
            pc.extract_features(db, cap.root, image_names=names, camera_mode=pc.CameraMode.SINGLE,
                                reader_options=reader, extraction_options=extraction, device=pc.Device.cpu)
        timings["features"] = time.perf_counter() - t

        matching = pc.FeatureMatchingOptions()
        matching.num_threads = o.num_threads
        t = time.perf_counter()
        with _quiet(pc):
            if o.matcher == "sequential":
                pairing = pc.SequentialPairingOptions()
                pairing.overlap = o.sequential_overlap
                pairing.quadratic_overlap = False
                pc.match_sequential(db, matching_options=matching, pairing_options=pairing, device=pc.Device.cpu)
            else:
                pc.match_exhaustive(db, matching_options=matching, device=pc.Device.cpu)
        timings["matching"] = time.perf_counter() - t

        db_stats = _database_stats(pc, db)
        mapping = pc.IncrementalPipelineOptions()
        mapping.num_threads = o.num_threads
        mapping.random_seed = o.seed
        mapping.mapper.random_seed = o.seed
        mapping.triangulation.random_seed = o.seed
        mapping.multiple_models = False  # one object, one model; the rest are unregistered frames
        mapping.extract_colors = False
        if not o.refine_intrinsics:
            mapping.ba_refine_focal_length = False
            mapping.ba_refine_principal_point = False
            mapping.ba_refine_extra_params = False
            mapping.mapper.abs_pose_refine_focal_length = False
            mapping.mapper.abs_pose_refine_extra_params = False
        (work / "sparse").mkdir(exist_ok=True)
        t = time.perf_counter()
        with _quiet(pc):
            models = pc.incremental_mapping(db, cap.root, work / "sparse", options=mapping)
        timings["mapping"] = time.perf_counter() - t
        if not models:
            raise PoseEstimationError(
                f"{cap.root}: COLMAP built no reconstruction ({db_stats['verified_pairs']} verified image pairs, "
                f"median {db_stats['median_keypoints']} features per image inside the mask). The object may have too "
                "little texture, or the views are too far apart: capture more frames, or lower peak_threshold")
        rec = max(models.values(), key=lambda r: r.num_reg_images())

        t = time.perf_counter()
        T_C_S, observations = self._cameras_and_observations(rec, names)
        registered = np.array([n in T_C_S for n in names], dtype=bool)
        unregistered = [cap.frames[i].name for i, ok in zip(idx, registered, strict=True) if not ok]
        frac = registered.mean()
        if frac < o.min_registered_fraction or registered.sum() < 2:
            raise PoseEstimationError(
                f"{cap.root}: only {registered.sum()} of {len(idx)} frames registered ({100 * frac:.0f}% < "
                f"min_registered_fraction {100 * o.min_registered_fraction:.0f}%); unregistered: "
                f"{_short_list(unregistered)}. Capture smaller steps between views, check the masks, or lower "
                "peak_threshold")
        if unregistered and o.on_unregistered == "error":
            raise PoseEstimationError(
                f"{cap.root}: {len(unregistered)} of {len(idx)} frames did not register: {_short_list(unregistered)}; "
                "set on_unregistered: drop to leave them out, or re-capture them")

        scale, scale_info = self._metric_scale(cap, idx, names, T_C_S, observations, rec)
        points = np.array([p.xyz for p in rec.points3D.values()], dtype=np.float64) * scale
        # Gauge: axes of the first registered camera, origin at the median sparse point (the object).
        first = names[int(np.flatnonzero(registered)[0])]
        T_S_first = invert(_scaled(T_C_S[first], scale))
        T_S_O = make_T(T_S_first[:3, :3], np.median(points, axis=0))
        T_O_S = invert(T_S_O)
        T_E_C = np.full((len(idx), 4, 4), np.nan)
        for k, n in enumerate(names):
            if registered[k]:
                T_E_C[k] = T_O_S @ invert(_scaled(T_C_S[n], scale))
        timings["scale_and_frames"] = time.perf_counter() - t

        report = {
            "estimator": "colmap", "pycolmap": str(pc.__version__),
            "frame": ("SfM object frame, NOT the end-effector frame: axes of the first registered camera "
                      f"({cap.frames[idx[int(np.flatnonzero(registered)[0])]].name}), origin at the median sparse point"),
            "frames": len(idx), "registered": int(registered.sum()), "unregistered": unregistered,
            "mask_source": mask_source, "matcher": o.matcher,
            "median_keypoints_per_image": db_stats["median_keypoints"], "verified_pairs": db_stats["verified_pairs"],
            "points3D": int(rec.num_points3D()),
            "mean_reprojection_error_px": round(float(rec.compute_mean_reprojection_error()), 4),
            "mean_track_length": round(float(rec.compute_mean_track_length()), 3),
            **scale_info,
            "seconds": {key: round(v, 3) for key, v in timings.items()},
        }
        if unregistered:
            report["warning"] = f"{len(unregistered)} frames did not register and were dropped: {_short_list(unregistered)}"
        return PoseEstimate(T_E_C=T_E_C, registered=registered, report=report).validate(len(idx))

    # ------------------------------------------------------------------ steps
    def _write_masks(self, cap: Capture, idx: list[int], names: list[str], root: Path) -> str:
        """COLMAP masks (0 = no features) at ``root/<image name>.png``. Returns the source used."""
        import cv2

        o = self.options
        source = o.mask_source
        if source == "auto":
            source = "masks" if all(cap.frames[i].mask_path is not None for i in idx) else "depth"
        kernel = np.ones((2 * o.mask_erode_px + 1,) * 2, np.uint8) if o.mask_erode_px else None
        for i, name in zip(idx, names, strict=True):
            if source == "masks":
                m = cap.load_mask(i)
                if m is None:
                    raise GautoaoError(f"{cap.root}: frame {cap.frames[i].name} has no mask (mask_source: masks); "
                                       "use mask_source: depth or auto")
            else:
                d = cap.load_depth(i)
                m = np.isfinite(d) & (d > 0)
                if o.max_depth_m is not None:
                    m &= d <= o.max_depth_m
            m8 = m.astype(np.uint8) * 255
            if kernel is not None:
                m8 = cv2.erode(m8, kernel)
            if not m8.any():
                raise PoseEstimationError(f"{cap.root}: frame {cap.frames[i].name} has an empty {source} mask: "
                                          "no object pixels to extract features from")
            atomic_write_png(root / f"{name}.png", m8)
        return source

    def _cameras_and_observations(self, rec: Any, names: list[str]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Per registered image name: T_C_S (4x4, SfM units) and its (xy (P,2), point3D ids (P,))."""
        wanted = set(names)
        T_C_S: dict[str, np.ndarray] = {}
        obs: dict[str, Any] = {}
        for img in rec.images.values():
            if img.name not in wanted or not _has_pose(img):
                continue
            cfw = img.cam_from_world
            cfw = cfw() if callable(cfw) else cfw  # a method in pycolmap >= 3.12, a property before
            T = np.eye(4)
            T[:3, :4] = np.asarray(cfw.matrix(), dtype=np.float64)
            T_C_S[img.name] = T
            pts = [(p.xy, p.point3D_id) for p in img.points2D if p.has_point3D()]
            xy = np.array([np.asarray(p[0], np.float64) for p in pts]).reshape(-1, 2)
            ids = np.array([p[1] for p in pts], dtype=np.int64)
            obs[img.name] = (xy, ids)
        return T_C_S, obs

    def _metric_scale(self, cap: Capture, idx: list[int], names: list[str], T_C_S: dict[str, np.ndarray],
                      obs: dict[str, Any], rec: Any) -> tuple[float, dict[str, Any]]:
        """Metres per SfM unit: median of depth / SfM-depth over observations on smooth valid depth."""
        ratios = []
        W, H = cap.intrinsics.width, cap.intrinsics.height
        r = _SCALE_WINDOW
        for i, name in zip(idx, names, strict=True):
            if name not in T_C_S or cap.frames[i].depth_path is None:
                continue
            xy, ids = obs[name]
            if len(ids) == 0:
                continue
            X = np.array([rec.points3D[int(j)].xyz for j in ids], dtype=np.float64)
            z_sfm = X @ T_C_S[name][2, :3] + T_C_S[name][2, 3]
            u = np.floor(xy[:, 0]).astype(int)  # COLMAP x in [u, u+1) is pixel u
            v = np.floor(xy[:, 1]).astype(int)
            inside = (u >= r) & (u < W - r) & (v >= r) & (v < H - r) & (z_sfm > 0)
            depth = cap.load_depth(i)
            win = np.stack([depth[v[inside] + dv, u[inside] + du] for dv in range(-r, r + 1)
                            for du in range(-r, r + 1)], axis=1)
            valid = np.all(np.isfinite(win) & (win > 0), axis=1)
            centre = depth[v[inside], u[inside]]
            smooth = valid & ((win.max(1) - win.min(1)) <= _SCALE_SMOOTH_REL * np.where(valid, centre, 1.0))
            ratios.append(centre[smooth] / z_sfm[inside][smooth])
        ratio = np.concatenate(ratios) if ratios else np.zeros(0)
        if len(ratio) < self.options.min_scale_samples:
            raise PoseEstimationError(
                f"{cap.root}: only {len(ratio)} sparse-point observations have valid, smooth depth (need "
                f"{self.options.min_scale_samples}); the metric scale cannot be set. Check the depth files and masks")
        scale = float(np.median(ratio))
        mad = float(np.median(np.abs(ratio - scale)))
        return scale, {"scale_m_per_unit": scale, "scale_samples": int(len(ratio)),
                       "scale_relative_spread": round(1.4826 * mad / scale, 5)}


# ---------------------------------------------------------------------- helpers
def _rel_name(cap: Capture, i: int) -> str:
    """Image path relative to the capture root, with forward slashes (COLMAP's image name)."""
    p = cap.frames[i].rgb_path
    try:
        return p.relative_to(cap.root).as_posix()
    except ValueError:
        raise GautoaoError(f"{cap.root}: frame {cap.frames[i].name} image {p} is outside the capture folder") from None


def _has_pose(img: Any) -> bool:
    has = getattr(img, "has_pose", True)
    return bool(has() if callable(has) else has)


def _scaled(T_C_S: np.ndarray, scale: float) -> np.ndarray:
    """The same camera with the SfM world scaled to metres (translation times ``scale``)."""
    T = T_C_S.copy()
    T[:3, 3] *= scale
    return T


def _database_stats(pc: Any, db_path: Path) -> dict[str, Any]:
    db = pc.Database.open(db_path) if hasattr(pc.Database, "open") else pc.Database(str(db_path))
    try:
        counts = [db.num_keypoints_for_image(im.image_id) for im in db.read_all_images()]
        _, geometries = db.read_two_view_geometries()
        # pairs that passed geometric verification with enough inliers for the mapper (its min_num_matches)
        verified = sum(len(g.inlier_matches) >= 15 for g in geometries)
        return {"median_keypoints": int(np.median(counts)) if counts else 0, "verified_pairs": int(verified)}
    finally:
        db.close()


def _short_list(names: list[str], n: int = 8) -> str:
    return ", ".join(names[:n]) + (f" (+{len(names) - n} more)" if len(names) > n else "")


class _quiet:
    """Silence COLMAP's per-image INFO logging (glog) for the duration; warnings still show."""

    def __init__(self, pc: Any) -> None:
        self._log = getattr(pc, "logging", None)
        self._old: int | None = None

    def __enter__(self) -> None:
        if self._log is not None and hasattr(self._log, "minloglevel"):
            self._old = self._log.minloglevel
            self._log.minloglevel = 1

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            self._log.minloglevel = self._old
