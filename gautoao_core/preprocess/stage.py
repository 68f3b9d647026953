"""The preprocess stage: ``gautoao run`` with ``stages: [preprocess]`` runs it alone.

For every frame of the capture: isolate the held object and gripper (segmenter masks prompted at
the projected object centre + a depth window in E), drop masks whose depth coverage R_d is below
theta_d, embed the kept masks of each level with CLIP, compute DINO features, and write it all
into ``RUN/preprocess/`` (layout in :mod:`gautoao_core.preprocess.io`). A frame with no usable
mask is excluded (``used: false`` with the reason). Per-frame results are cached by a key over
the frame's content, the models' identities and the options, so a re-run recomputes nothing.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..cachefile import StaleCache, npz_arrays, read_cache
from ..capture import Capture, atomic_write_bytes, atomic_write_json, atomic_write_png, read_capture
from ..errors import ConfigError
from ..logs import get_logger
from ..progress import progress
from ..threadpools import blas_threads
from ..truth import GroundTruth
from ..types import LEVELS, ImageInput
from .config import PreprocessConfig
from .features import level_maps, upsample_dense
from .io import cached_key, save_frame_features
from .isolation import depth_window, isolate, prompts_for
from .records import FrameReport, FramesIndex, FrameStatus, PreprocessReport

log = get_logger(__name__)
_ENTRY_KEYS = {"index", "name", "key", "used", "reason", "n_masks", "masks"}


def _cached_entry(path: Path) -> dict[str, Any]:
    """A frame's cached decisions (frames/<name>.json); StaleCache unless every field the stage and
    its report read has the type the stage writes (a cache is never trusted)."""
    entry = json.loads(path.read_text())
    if not isinstance(entry, dict) or not _ENTRY_KEYS <= set(entry):
        raise StaleCache("not a frame entry")
    n, masks = entry["n_masks"], entry["masks"]
    ok = (isinstance(entry["index"], int) and not isinstance(entry["index"], bool)
          and all(isinstance(entry[k], str) for k in ("name", "key", "reason"))
          and isinstance(entry["used"], bool)
          and isinstance(n, dict) and all(isinstance(n.get(lv), int) for lv in LEVELS)
          and isinstance(masks, list)
          and all(isinstance(m, dict) and isinstance(m.get("kept"), bool) and isinstance(m.get("reason"), str)
                  for m in masks))
    if not ok:
        raise StaleCache("a frame entry with missing or mistyped fields")
    return entry


def frame_key(rgb: np.ndarray, depth: np.ndarray, labels: np.ndarray | None, T_E_C: np.ndarray,
              identities: list[str], options: dict[str, Any]) -> str:
    h = hashlib.sha256()
    for arr in (rgb, depth, labels if labels is not None else np.zeros(0), T_E_C):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(json.dumps([identities, options], sort_keys=True, default=str).encode())
    return h.hexdigest()[:32]


class Preprocessor:
    """Runs the per-frame work with built components (usable outside the pipeline too)."""

    def __init__(self, cfg: PreprocessConfig, segmenter: Any, clip: Any, dino: Any) -> None:
        if getattr(clip, "family", None) != "clip":
            raise ConfigError(f"preprocess.clip.plugin: '{cfg.clip.plugin}' is a {getattr(clip, 'family', '?')} "
                              "model; a CLIP-family feature extractor is needed here")
        if getattr(dino, "family", None) != "dino":
            raise ConfigError(f"preprocess.dino.plugin: '{cfg.dino.plugin}' is a {getattr(dino, 'family', '?')} "
                              "model; a DINO-family feature extractor is needed here")
        self.cfg, self.segmenter, self.clip, self.dino = cfg, segmenter, clip, dino
        self.identities = [segmenter.identity(), clip.identity(), dino.identity()]
        self.options = cfg.model_dump(mode="json", exclude={"segmenter", "clip", "dino"})

    def run(self, cap: Capture, out: Path, show_progress: bool = True) -> FramesIndex:
        (out / "masks").mkdir(parents=True, exist_ok=True)
        (out / "features").mkdir(parents=True, exist_ok=True)
        (out / "frames").mkdir(parents=True, exist_ok=True)
        self.dino_basis = self._dino_basis(cap, out)
        w, h = cap.intrinsics.width, cap.intrinsics.height
        s = self.cfg.feature_stride
        fsize = [w // s, h // s]
        entries, reused = [], 0
        for i in progress(range(len(cap)), desc="preprocess", unit="frame", disable=not show_progress):
            entry, hit = self._frame(cap, i, out, fsize)
            entries.append(entry)
            reused += hit
        report = PreprocessReport(theta_d=self.cfg.theta_d, frames=[FrameReport.model_validate(e) for e in entries])
        index = FramesIndex(frames=[FrameStatus.model_validate(f.model_dump(include=set(FrameStatus.model_fields)))
                                    for f in report.frames],
                            clip_dim=int(self.clip.dim),
                            dino_dim=int(self.dino.dim if self.dino_basis is None else self.dino_basis.shape[0]),
                            dino_model_dim=int(self.dino.dim), feature_stride=s, feature_size=fsize,
                            mask_stride=self.cfg.mask_stride, theta_d=self.cfg.theta_d, models=self.identities,
                            reused_from_cache=reused)
        index.write(out / FramesIndex.FILE)
        report.write(out / PreprocessReport.FILE)
        atomic_write_bytes(out / "report.md", _report_md(report).encode())
        return index

    def _dino_basis(self, cap: Capture, out: Path) -> np.ndarray | None:
        """(k, D) orthonormal rows: top right-singular vectors of DINO features of a few frames.

        Uncentred on purpose: the projection then keeps dot products (and so the cosine
        similarities the flood fill uses) as well as any rank-k map can. Cached in dino_pca.npz with the
        frames it came from: a capture that grew keeps the basis, and so its cached frames.
        """
        k = self.cfg.dino_pca_dim
        if k is None or k >= self.dino.dim:
            return None
        picks = np.unique(np.linspace(0, len(cap) - 1, min(self.cfg.pca_frames, len(cap))).round().astype(int))

        def key_of(frames: Any) -> str:
            h = hashlib.sha256(json.dumps([self.dino.identity(), k], sort_keys=True).encode())
            for i in frames:
                h.update(cap.load_rgb(int(i)).tobytes())
            return h.hexdigest()[:32]

        key = key_of(picks)

        def cached(path: Path) -> np.ndarray | None:
            z = npz_arrays(path, "key", "components", "picks")
            stored = [int(i) for i in z["picks"]]
            # a capture that grew (`gautoao capture --resume --views`) keeps the basis of the frames it was
            # computed from, so every cached frame stays valid
            if str(z["key"]) != key and not (stored and max(stored) < len(cap) and str(z["key"]) == key_of(stored)):
                return None
            if z["components"].shape != (k, self.dino.dim):
                raise StaleCache(f"components of shape {z['components'].shape}")
            return z["components"].astype(np.float32)

        path = out / "dino_pca.npz"
        comps = read_cache(path, cached)
        if comps is not None:
            return comps
        rng = np.random.default_rng(0)
        samples = []
        for i in picks:
            i = int(i)
            image = ImageInput(rgb=cap.load_rgb(i), truth=GroundTruth.of_view(cap.load_labels(i), i, cap.ground_truth))
            f = self.dino.dense(image).reshape(-1, self.dino.dim)
            samples.append(f[rng.choice(len(f), min(len(f), 4000), replace=False)])
        x = np.concatenate(samples).astype(np.float64)
        evals, evecs = np.linalg.eigh(x.T @ x)  # right-singular vectors of x, via the (D, D) Gram matrix
        comps = np.ascontiguousarray(evecs[:, ::-1][:, :k].T).astype(np.float32)
        import io

        buf = io.BytesIO()
        np.savez(buf, key=np.array(key), components=comps, picks=picks)
        atomic_write_bytes(path, buf.getvalue(), durable=False)
        return comps

    def _frame(self, cap: Capture, i: int, out: Path,
               fsize: list[int]) -> tuple[dict[str, Any], bool]:
        f = cap.frames[i]
        T_E_C = cap.pose(i)
        rgb, depth, labels = cap.load_rgb(i), cap.load_depth(i), cap.load_labels(i)
        basis_id = "" if self.dino_basis is None else hashlib.sha256(self.dino_basis.tobytes()).hexdigest()[:16]
        key = frame_key(rgb, depth, labels, T_E_C, self.identities + [basis_id], self.options)
        entry_path = out / "frames" / f"{f.name}.json"
        feat_path = out / "features" / f"{f.name}.npz"
        cached = read_cache(entry_path, _cached_entry)
        if cached is not None and cached["key"] == key and (not cached["used"] or cached_key(feat_path) == key):
            log.debug(f"{f.name}: from the cache")
            return cached, True
        t0 = time.perf_counter()
        K = cap.intrinsics.K
        iso_opts = self.cfg.isolation
        image = ImageInput(rgb=rgb, truth=GroundTruth.of_view(labels, i, cap.ground_truth))
        window = depth_window(depth, K, T_E_C, iso_opts)
        prompts = prompts_for(K, T_E_C, depth.shape, iso_opts)
        masks = self.segmenter.segment(image, prompts).validate(*depth.shape)
        iso = isolate({lv: masks.levels[lv].masks for lv in LEVELS}, depth, window, theta_d=self.cfg.theta_d,
                      min_pixels=self.cfg.min_mask_pixels, opts=iso_opts, box=prompts.box)
        entry: dict[str, Any] = {"index": i, "name": f.name, "key": key,
                                 "masks": [d.to_json() for d in iso.decisions],
                                 "n_masks": {lv: int(len(iso.kept[lv])) for lv in LEVELS}}
        if not iso.usable:
            n_whole = len(masks.levels["whole"])
            entry.update(used=False, reason=(f"no usable object mask: {n_whole} whole-level masks, none passed "
                                             "the depth-coverage filter and the depth window"))
            feat_path.unlink(missing_ok=True)
        else:
            kept: dict[str, np.ndarray] = {lv: masks.levels[lv].masks[iso.kept[lv]] for lv in LEVELS}
            emb: dict[str, np.ndarray] = {lv: self.clip.embed_masks(image, kept[lv]) for lv in LEVELS}
            r = self.cfg.feature_stride // self.cfg.mask_stride  # index-map pixels per feature pixel (per side)
            seg = level_maps(kept, self.cfg.mask_stride)
            seg = {lv: m[: fsize[1] * r, : fsize[0] * r] for lv, m in seg.items()}
            dense = self.dino.dense(image)
            if self.dino_basis is not None:  # linear, so projecting before the bilinear upsampling is exact
                dense = dense @ self.dino_basis.T
            dino = upsample_dense(dense, (fsize[0], fsize[1]))
            save_frame_features(feat_path, seg, emb, dino, key)
            entry.update(used=True, reason="ok")
        atomic_write_png(out / "masks" / f"{f.name}.png", iso.object_mask.astype(np.uint8) * 255)
        entry["seconds"] = round(time.perf_counter() - t0, 4)
        atomic_write_json(entry_path, entry)
        return entry, False


def _report_md(report: PreprocessReport) -> str:
    entries, theta_d = report.frames, report.theta_d
    used = sum(e.used for e in entries)
    lines = ["# Preprocess report", "", f"{used} of {len(entries)} frames used; depth-coverage threshold "
             f"theta_d = {theta_d:.2f} (R_d = mask pixels with depth / mask pixels).", "",
             "| frame | used | kept (subpart/part/whole) | dropped: low R_d | dropped: outside object | reason |",
             "|---|---|---|---|---|---|"]
    for e in entries:
        low = sum(1 for m in e.masks if not m["kept"] and "R_d" in m["reason"])
        out = sum(1 for m in e.masks if not m["kept"] and "inside" in m["reason"])
        n = e.n_masks
        lines.append(f"| {e.name} | {'yes' if e.used else 'no'} | {n['subpart']}/{n['part']}/{n['whole']} | "
                     f"{low} | {out} | {e.reason} |")
    return "\n".join(lines) + "\n"


def run(ctx: Any) -> FramesIndex:
    """Pipeline entry point."""
    cfg: PreprocessConfig = ctx.cfg.preprocess
    cap = read_capture(ctx.capture_dir, verify="header")
    pre = Preprocessor(cfg, cfg.segmenter.create(ctx.registry), cfg.clip.create(ctx.registry),
                       cfg.dino.create(ctx.registry))
    with blas_threads(cfg.blas_threads):  # after the plugins load torch: its OpenMP runtime is found too
        index = pre.run(cap, ctx.preprocess_dir)
    used = len(index.used())
    log.info(f"{used}/{len(index.frames)} frames usable ({index.reused_from_cache} from cache); "
             f"report: {ctx.preprocess_dir / 'report.md'}")
    if used == 0:
        from ..errors import GautoaoError

        raise GautoaoError(f"preprocess: no frame has a usable object mask; see {ctx.preprocess_dir / 'report.md'} "
                           "(check preprocess.isolation.center_E / radius_m, or lower theta_d)")
    return index
