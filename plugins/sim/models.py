"""Simulated foundation models: ``sim-sam``, ``sim-clip`` and ``sim-dino`` (simulations, no weights).

They read the ground truth an :class:`~gautoao_core.types.ImageInput` carries for simulations
(its ``truth``, a :class:`~gautoao_core.truth.GroundTruth`: labels, view id, label names, object
description) and corrupt it the way the real
models err. Every corruption is an option with a documented default, set once for realism; a
single ``strength`` multiplies all of them (0 = ideal model, 1 = the defaults). Randomness is
drawn from ``(seed, view_id, ...)``, so a view always gets the same answer and different views
err differently.

The LangSplat failure at the coarse level (the object query lights up only part of the object in
some views) comes from the pair: in a share ``whole_split_prob`` of the views sim-sam's whole
level stops at a part boundary and splits the object in two, and sim-clip encodes a mask as *the
object* only when it covers at least ``whole_coverage`` of the object's visible pixels (otherwise
as the part it mostly shows) -- so in those views only the larger piece answers the object query.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from gautoao_core.errors import GautoaoError
from gautoao_core.interfaces import FeatureExtractor, Segmenter
from gautoao_core.registry import PluginOptions
from gautoao_core.truth import PART_BASE, GroundTruth
from gautoao_core.types import ImageInput, LevelMasks, MaskSet, Prompts, check_shape

from . import SimClipOptions, SimDinoOptions, SimSamOptions


def _need_truth(image: ImageInput, who: str) -> GroundTruth:
    check_shape("ImageInput.rgb", image.rgb, (None, None, 3), np.uint8)
    if image.truth is None:
        raise GautoaoError(f"{who} is a simulation that derives its output from ground-truth labels, but this image "
                           "has none; use a capture with labels/ (the sim camera writes them) or a real model plugin")
    h, w = image.rgb.shape[:2]
    check_shape("GroundTruth.labels", image.truth.labels, (h, w), np.uint8)
    return image.truth


def _identity(name: str, opts: PluginOptions) -> str:
    return f"{name}:" + json.dumps(opts.model_dump(mode="json"), sort_keys=True)


def _seed(*parts: Any) -> list[int]:
    return [zlib.crc32(str(p).encode()) for p in parts]


def background_regions(rgb: np.ndarray, bg: np.ndarray, min_area: int) -> list[np.ndarray]:
    """Split the background pixels ``bg`` (bool HxW) into regions of similar smoothed colour.

    Stands in for what a segmenter finds in the static scene (table, wall, clutter): the image is
    box-blurred, each channel quantised to 3 levels, and connected areas of one colour code kept.
    """
    import cv2

    blur = cv2.blur(rgb, (9, 9))
    code = (blur.astype(np.int32) * 3 // 256) @ np.array([9, 3, 1])
    code = np.where(bg, code, -1)
    out = []
    for c in np.unique(code[bg]):
        n, comp, stats, _ = cv2.connectedComponentsWithStats((code == c).astype(np.uint8), connectivity=8)
        for i in range(1, n):
            if stats[i, cv2.CC_STAT_AREA] >= min_area:
                out.append(comp == i)
    return out




# ============================================================================= sim-sam
def label_regions(mask: np.ndarray, min_area: int, join_dashes: bool = False) -> list[np.ndarray]:
    """The regions of one label's pixels (bool (H, W)) that the simulated segmenter reports, each of at
    least ``min_area`` pixels: its connected regions, or with ``join_dashes`` pixels with a gap of at most
    two pixels between them as one region. The labels are point samples (the pixel centre's ray), so a
    part thinner than a pixel is labelled in dashes where the rays miss it; the image shows it whole (an
    edge pixel blends what its area covers), and SAM segments the image."""
    import cv2

    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) if join_dashes else mask.astype(np.uint8)
    n, comp, _, _ = cv2.connectedComponentsWithStats(grown, connectivity=8)
    comp[~mask] = 0
    areas = np.bincount(comp.ravel(), minlength=n)
    return [comp == i for i in range(1, n) if areas[i] >= min_area]


class SimSam(Segmenter):
    """Simulated SAM automatic mask generator: three-level masks from ground-truth labels.

    part: each connected region of each part label, the gripper, background regions;
    subpart: parts split by colour (two clusters when clearly different) and along their long
    axis into pieces of about ``subpart_px``; whole: the object, the object with the gripper,
    the gripper, and the background regions. Then the corruptions (missed, merged, boundary
    noise) and scores like SAM's predicted IoU. Prompts are ignored: it simulates SAM's
    automatic mask generation (a point grid), which is what the preprocess stage uses.
    """

    def __init__(self, options: SimSamOptions) -> None:
        self.options = options

    def identity(self) -> str:
        return _identity("sim-sam", self.options)

    def segment(self, image: ImageInput, prompts: Prompts | None = None) -> MaskSet:

        truth = _need_truth(image, "sim-sam")
        labels = truth.labels
        o = self.options
        H, W = labels.shape
        obj = labels >= PART_BASE
        bg_regions = background_regions(image.rgb, labels == 0, max(o.min_area_px, int(o.bg_min_area_frac * H * W)))
        parts: list[np.ndarray] = []
        part_ids: list[int] = []
        for lab in np.unique(labels):
            if lab == 0:
                continue
            for region in label_regions(labels == lab, o.min_area_px, o.join_dashes):
                parts.append(region)
                part_ids.append(int(lab))
        subparts: list[np.ndarray] = []
        for m in parts:
            subparts += self._split(image.rgb, m)
        whole: list[np.ndarray] = []
        rng_view = np.random.default_rng(_seed(o.seed, truth.view_id, "whole"))
        if obj.any():
            split = rng_view.random() < min(1.0, o.whole_split_prob * o.strength)
            if split and len(set(part_ids) - {1}) >= 2:
                whole += self._split_object(labels)
            else:
                whole.append(obj)
                if (labels == 1).any():
                    whole.append(obj | (labels == 1))
        if (labels == 1).any():
            whole.append(labels == 1)
        levels = {}
        for name, masks in (("subpart", subparts + bg_regions), ("part", parts + bg_regions), ("whole", whole + bg_regions)):
            rng = np.random.default_rng(_seed(o.seed, truth.view_id, name))
            ms, sc = self._corrupt(masks, rng)
            levels[name] = LevelMasks(ms, sc)
        return MaskSet(levels).validate(H, W)

    def _split(self, rgb: np.ndarray, m: np.ndarray) -> list[np.ndarray]:
        """Sub-regions of one part region: by colour when two clear clusters exist, then along its long axis."""
        import cv2

        o = self.options
        pieces = [m]
        px = rgb[m].astype(np.float64)
        if len(px) >= 4 * o.min_area_px:
            lum = px @ np.array([0.299, 0.587, 0.114])
            thr = np.median(lum)
            lo, hi = px[lum <= thr].mean(0), px[lum > thr].mean(0) if (lum > thr).any() else px.mean(0)
            if np.linalg.norm(hi - lo) > 60:  # e.g. petals vs the seed disc of a blossom
                sel = np.zeros_like(m)
                sel[m] = lum > thr
                pieces = []
                for region in (sel, m & ~sel):
                    n, comp, stats, _ = cv2.connectedComponentsWithStats(region.astype(np.uint8), connectivity=8)
                    pieces += [comp == i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= o.min_area_px]
        out = []
        for p in pieces:
            area = int(p.sum())
            k = int(np.clip(round(area / o.subpart_px), 1, 4))
            if k == 1:
                out.append(p)
                continue
            v, u = np.nonzero(p)
            pts = np.stack([u, v], 1).astype(np.float64)
            c = pts - pts.mean(0)
            sxx, syy, sxy = (c[:, 0] ** 2).sum(), (c[:, 1] ** 2).sum(), (c[:, 0] * c[:, 1]).sum()
            theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # long axis of the region (closed form, 2x2)
            axis = np.array([np.cos(theta), np.sin(theta)])
            s = c @ axis
            edges = np.quantile(s, np.linspace(0, 1, k + 1))
            idx = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, k - 1)
            for j in range(k):
                q = np.zeros_like(p)
                q[v[idx == j], u[idx == j]] = True
                if q.sum() >= o.min_area_px:
                    out.append(q)
        return out

    @staticmethod
    def _split_object(labels: np.ndarray) -> list[np.ndarray]:
        """The object cut at a part boundary: the biggest parts up to ~2/3 of the object, and the rest."""
        ids, counts = np.unique(labels[labels >= PART_BASE], return_counts=True)
        order = np.argsort(-counts)
        total, acc, first = counts.sum(), 0, []
        for i in order:
            first.append(ids[i])
            acc += counts[i]
            if acc >= 0.62 * total:
                break
        a = np.isin(labels, first)
        b = (labels >= PART_BASE) & ~a
        return [m for m in (a, b) if m.any()]

    def _corrupt(self, masks: list[np.ndarray], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        o = self.options
        s = o.strength
        H, W = (masks[0].shape if masks else (1, 1))
        kept = [m for m in masks if rng.random() >= min(1.0, o.miss_prob * s)]
        merged_flags = [False] * len(kept)
        if len(kept) > 1 and o.merge_prob * s > 0:
            kernel = np.ones((5, 5), np.uint8)
            i = 0
            while i < len(kept):
                if rng.random() < min(1.0, o.merge_prob * s):
                    grown = cv2.dilate(kept[i].astype(np.uint8), kernel) > 0
                    area = kept[i].sum()
                    # SAM merges neighbours of similar size (two leaves), not an object with the wall.
                    touching = [j for j in range(len(kept)) if j != i and (grown & kept[j]).any()
                                and 0.25 <= kept[j].sum() / area <= 4.0]
                    if touching:
                        j = touching[int(rng.integers(len(touching)))]
                        kept[i] = kept[i] | kept[j]
                        merged_flags[i] = True
                        del kept[j], merged_flags[j]
                        if j < i:
                            i -= 1
                i += 1
        out, scores = [], []
        amp = o.boundary_px * s * W / 640.0
        for m, merged in zip(kept, merged_flags, strict=True):
            if amp > 0:
                m8 = m.astype(np.uint8)
                d_in = cv2.distanceTransform(m8, cv2.DIST_L2, 3)
                d_out = cv2.distanceTransform(1 - m8, cv2.DIST_L2, 3)
                sd = d_in - d_out  # > 0 inside
                coarse = rng.standard_normal((max(2, H // 12), max(2, W // 12))).astype(np.float32)
                field = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_CUBIC) * amp
                m = sd + field > 0.5
            area = int(m.sum())
            if area < o.min_area_px:
                continue
            out.append(m)
            score = 0.97 - 0.08 * abs(rng.normal()) * s - (0.12 if merged else 0.0)
            scores.append(float(np.clip(score, 0.5, 1.0)))
        arr = np.stack(out) if out else np.zeros((0, H, W), bool)
        return arr, np.asarray(scores, np.float32)




# ============================================================================= sim-clip
class SimClip(FeatureExtractor):
    """Simulated CLIP: deterministic text embeddings (:mod:`.text`) and per-mask image embeddings.

    A mask's image embedding is the text embedding of what the mask shows: the object
    description when it covers most of the object, else its majority label's name (with some of
    the object description as context and the other labels under it mixed in by area), plus
    view-dependent noise and occasional confusion with another label in the view.
    """

    family = "clip"

    def __init__(self, options: SimClipOptions) -> None:
        from .text import TextEmbedder, default_synonym_groups

        self.options = options
        self.text = TextEmbedder(options.dim, default_synonym_groups() + [list(g) for g in options.extra_synonyms])

    @property
    def dim(self) -> int:
        return self.options.dim

    def identity(self) -> str:
        return _identity("sim-clip", self.options)

    def embed_text(self, texts: Sequence[str]) -> np.ndarray:
        return self.text.embed_many(list(texts))

    def _noise(self, key: Sequence[Any], norm: float) -> np.ndarray:
        if norm <= 0:
            return np.zeros(self.dim)
        v = np.random.default_rng(_seed(*key)).standard_normal(self.dim)
        return v / np.linalg.norm(v) * norm

    def embed_masks(self, image: ImageInput, masks: np.ndarray) -> np.ndarray:
        truth = _need_truth(image, "sim-clip")
        labels = truth.labels
        H, W = labels.shape
        check_shape("masks", masks, (None, H, W), np.bool_)
        o = self.options
        s = o.strength
        names = {0: "background", 1: "gripper"}
        names.update({int(k): v for k, v in (truth.label_names or {}).items()})
        desc = truth.object_description or "an object"
        e_desc = self.text.embed(desc)
        n_obj = int((labels >= PART_BASE).sum())
        present = [int(x) for x in np.unique(labels)]
        rng = np.random.default_rng(_seed(o.seed, truth.view_id, "clip-masks"))
        out = np.zeros((masks.shape[0], self.dim), np.float32)
        flat = labels.reshape(-1)
        for i, m in enumerate(masks):
            under = flat[m.reshape(-1)]
            if under.size == 0:
                out[i] = self.text.embed("")
                continue
            ids, counts = np.unique(under, return_counts=True)
            frac = counts / counts.sum()
            cov = counts[ids >= PART_BASE].sum() / n_obj if n_obj else 0.0
            main = int(ids[np.argmax(counts)])
            if rng.random() < min(1.0, o.confusion_prob * s) and len(present) > 1:
                main = int(rng.choice([p for p in present if p != main]))
                cov = 0.0
            mix = sum(f * self.text.embed(names.get(int(lab), f"part {lab}")) for lab, f in zip(ids, frac, strict=True)
                      if int(lab) != main)
            if cov >= o.whole_coverage:
                concept = "object"
                v = e_desc + 0.25 * mix
            else:
                concept = str(main)
                v = self.text.embed(names.get(main, f"part {main}")) + 0.5 * mix
                if main >= PART_BASE:
                    v = v + o.context_weight * e_desc
            v = v + self._noise((o.seed, truth.view_id, concept), o.view_noise * s)
            v = v + rng.standard_normal(self.dim) / np.sqrt(self.dim) * o.mask_noise * s
            out[i] = v / np.linalg.norm(v)
        return out




# ============================================================================= sim-dino
class SimDino(FeatureExtractor):
    """Simulated DINO: dense patch features grouping pixels by instance.

    A patch's feature is the area-weighted mix of instance vectors under it: the held object
    (one vector shared by its parts, plus a smaller per-part vector), the gripper, and background
    regions (by smoothed colour); foreground instances share a common direction and background ones
    the opposite, so the first principal component separates them, unless a view's background
    gain (``background_variability``) or the texture term dominates. Plus texture and noise.
    """

    family = "dino"

    def __init__(self, options: SimDinoOptions) -> None:
        self.options = options
        self._u = self._vec("fg-axis")

    @property
    def dim(self) -> int:
        return self.options.dim

    def identity(self) -> str:
        return _identity("sim-dino", self.options)

    def _vec(self, key: str) -> np.ndarray:
        v = np.random.default_rng(_seed("dino", key)).standard_normal(self.options.dim)
        return v / np.linalg.norm(v)

    def dense(self, image: ImageInput) -> np.ndarray:
        import cv2

        truth = _need_truth(image, "sim-dino")
        labels = truth.labels
        o = self.options
        s = o.strength
        H, W = labels.shape
        h, w = H // o.stride, W // o.stride
        if h < 1 or w < 1:
            raise GautoaoError(f"sim-dino: image {W}x{H} is smaller than one {o.stride}-pixel patch")
        rng = np.random.default_rng(_seed(o.seed, truth.view_id, "dino"))
        bg_gain = float(np.exp(rng.normal(0.0, o.background_variability * s)))
        # Instance of each pixel: 0.. background colour codes, then gripper, then object.
        blur = cv2.blur(image.rgb, (9, 9))
        code = (blur.astype(np.int32) * 3 // 256) @ np.array([9, 3, 1])
        inst = np.where(labels == 0, code, np.where(labels == 1, 27, 28 + labels.astype(np.int32)))
        keys = np.unique(inst)
        vecs = []
        for k in keys:
            if k < 27:
                vecs.append(-0.6 * self._u + 0.25 * bg_gain * self._vec(f"bg{k}"))
            elif k == 27:
                vecs.append(0.8 * self._u + 0.3 * self._vec("gripper"))
            else:
                vecs.append(1.0 * self._u + 0.3 * self._vec("object") + 0.2 * self._vec(f"part{k}"))
        V = np.stack(vecs)
        lut = np.searchsorted(keys, inst[: h * o.stride, : w * o.stride])
        cell = (np.arange(h)[:, None] * w + np.arange(w)[None, :])
        cell = np.repeat(np.repeat(cell, o.stride, 0), o.stride, 1)
        counts = np.zeros((h * w, len(keys)))
        np.add.at(counts, (cell.ravel(), lut.ravel()), 1.0)
        F = (counts / counts.sum(1, keepdims=True)) @ V
        if o.texture_weight > 0 and s > 0:
            px = image.rgb[: h * o.stride, : w * o.stride].astype(np.float64) / 255.0
            px = px.reshape(h, o.stride, w, o.stride, 3)
            stats = np.concatenate([px.mean((1, 3)), px.std((1, 3))], -1).reshape(h * w, 6)
            P = np.random.default_rng(_seed("dino-texture")).standard_normal((6, o.dim)) / np.sqrt(o.dim)
            F = F + o.texture_weight * s * np.einsum("ij,jk->ik", stats - stats.mean(0), P)
        if o.noise > 0 and s > 0:
            F = F + rng.standard_normal(F.shape) * (o.noise * s / np.sqrt(o.dim))
        return F.reshape(h, w, o.dim).astype(np.float32)
