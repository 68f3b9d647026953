"""The two-stage TOAO query (GauTOAO mode) and the single-query LangSplat baseline, in 3D.

GauTOAO mode, for an object phrase and a part phrase:

1. object relevancy per Gaussian at the coarse CLIP level (``object_level``, default ``whole``);
2. a DINO foreground mask: DINO features are rendered from a virtual view that looks along the
   object's axis of least extent (it sees the largest silhouette: for an object held in a gripper
   there is no table to look down on); their first principal component, thresholded at zero,
   splits the render in two; the side whose rendered object relevancy is higher is foreground
   (the sign is chosen automatically, no image-coverage rule needed);
3. the seed is the most relevant pixel inside that mask, back-projected with the rendered depth,
   then snapped to the most object-relevant Gaussian near that point;
4. a flood fill from the seed over a k-nearest-neighbour graph of Gaussians (edges no longer than
   ``fill_radius_m``) gives the whole object. Which Gaussians it may enter is set by
   ``fill_reference``:

   * ``contrast`` (default): prototypes, the mean features of the clearly object-like
     Gaussians (normalised object relevancy >= ``object_relevancy_min``) and of the clearly
     other ones (<= ``other_relevancy_max``: for an object in a gripper, mostly the gripper),
     for DINO and for the finest CLIP level (``contrast_features``). A Gaussian may join when it
     is closer to the object prototype than to the other one (cosine, by ``fill_margin``) in any
     of them. DINO's coarse patches blur the object into the gripper where they touch; the
     finest CLIP level, lifted from masks of the parts themselves, keeps that part of the object.
     The criterion does not hang on one seed, so parts whose DINO features differ from the
     seed's (a knife's handle from its blade) stay in the object. With too few clearly other
     Gaussians, or prototypes that are nearly the same, there is nothing to contrast and the
     fill keeps everything connected to the seed;
   * ``seed``: LERF-TOGO's criterion, cosine similarity to the seed's DINO feature of at least
     ``fill_similarity``;

   With the gripper's geometry (the capture's tool model, :mod:`.gripper`; ``gripper_model``, off by default), the
   gripper is told apart by where it is, not by how it looks: every Gaussian whose centre lies in
   the modelled gripper (grown by ``gripper_margin_m``) is gripper, and the fill takes every other
   Gaussian connected to the seed. What the fingers hold stays object, however much its DINO or
   CLIP features blur into the gripper's where they touch; ``fill_reference`` is then not used;
5. part relevancy at the finest level (``part_level``, default ``subpart``) with the part phrase,
   min-max normalised inside the object and thresholded at ``part_threshold``, restricted to the
   pieces of the graph that hold at least ``part_min_piece`` of the largest one and that the capture
   views support (each owns at least ``part_support_px`` pixels in ``part_support_views`` fitted
   views, :mod:`.support`; without the views, the fraction alone), gives the part.
   Inside the object every Gaussian also looks like the object, so the canonical negatives alone
   say nothing about which part it is: the part must also beat its context in the object. The
   object phrase (``object_as_negative``) suppresses a part that is most of the object (a held
   padlock's body looks like the padlock); the object's *other known parts*
   (``other_parts_as_negatives``) suppress where a part blends into a sibling of the same material
   (a screwdriver's tip into its shaft). With both, a Gaussian needs to beat only one of the two
   contexts (:func:`part_negatives`, ``relevancy(..., alternatives=)``); without other parts the
   object phrase is the context.

LangSplat mode: one relevancy query with the part phrase at each level; the level with the highest
peak relevancy wins; the part is the set of Gaussians above the threshold of its normalised
relevancy; no object grouping.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..errors import GautoaoError, ShapeError
from ..types import LEVELS, check_shape
from .graph import components, flood_fill, knn_graph, largest_component, piece_labels
from .gripper import ToolModel
from .outputs import QueryResult
from .relevancy import l2_normalise, relevancy
from .similarities import TextSimilarities
from .support import SupportViews, supported_part
from .virtual_view import dino_foreground, row_norms


class TwoStageOptions(BaseModel):
    """Thresholds of the two-stage query (defaults set once on the simulated default, see docs)."""

    model_config = ConfigDict(extra="forbid")

    object_level: str = Field("whole", description="CLIP level of the object query (coarse).")
    part_level: str = Field("subpart", description="CLIP level of the part query (finest).")
    view_size: int = Field(64, ge=16, description=("Width and height (px) of the virtual view the DINO mask is rendered in; it only picks the seed pixel, "
        "the flood fill then takes the seed's connected piece."))
    knn: int = Field(32, ge=2, description=(
        "Neighbours per Gaussian in the flood-fill graph (densification leaves clumps of near-identical clones: "
        "with too few neighbours the graph falls apart into islands)."))
    fill_radius_m: float = Field(0.015, gt=0, description="Longest graph edge (m) the flood fill may cross.")
    fill_reference: Literal["contrast", "seed"] = Field("contrast", description=("What a Gaussian's DINO feature is compared with to join the object: 'contrast', the object prototype "
        "against the not-object one (see fill_margin); 'seed', the seed's feature (fill_similarity)."))
    object_relevancy_min: float = Field(0.9, ge=0, le=1, description=(
        "contrast fill: Gaussians whose object relevancy, min-max normalised over the solid model, is at least "
        "this make the object prototype."))
    other_relevancy_max: float = Field(0.5, ge=0, le=1, description=(
        "contrast fill: Gaussians at or below this normalised object relevancy make the not-object prototype."))
    fill_margin: float = Field(0.0, ge=-1, le=1, description=("contrast fill: join when (cos to object prototype - cos to other) / (1 - cos between them) is at least this "
        "(1 at the object prototype, -1 at the other, 0 equidistant)."))
    contrast_features: list[Literal["dino", "subpart", "part", "whole"]] = Field(["dino", "subpart"], min_length=1, description=("contrast fill: the per-Gaussian features ('dino' or a CLIP level) the prototypes are built from; a Gaussian "
        "joins when it is nearer the object prototype in any of them."))
    contrast_min_gaussians: int = Field(20, ge=1, description=(
        "contrast fill: with fewer clearly-not-object Gaussians than this there is nothing to contrast against and "
        "every Gaussian connected to the seed joins."))
    contrast_max_cosine: float = Field(0.98, ge=-1, le=1, description=(
        "contrast fill: prototypes more alike than this (cosine) are not told apart; every Gaussian connected to "
        "the seed joins."))
    fill_similarity: float = Field(0.0, ge=-1, le=1, description=(
        "seed fill: cosine similarity to the seed's DINO feature a Gaussian needs to join the object (0: not "
        "pointing away from it)."))
    other_parts_as_negatives: bool = Field(True, description=("Stage 2: the part must also beat the object's other known parts; with object_as_negative, beating the "
        "object phrase or every other part suffices. Without other parts: the object phrase alone."))
    object_as_negative: bool = Field(True, description=("Stage 2: the part must also beat the object phrase (see other_parts_as_negatives); both false = the "
        "canonical negatives only, as LangSplat."))
    part_threshold: float = Field(0.5, ge=0, le=1, description=(
        "Part = object Gaussians whose min-max normalised part relevancy (within the object) exceeds this."))
    part_min_piece: float = Field(0.2, gt=0, le=1, description=(
        "The part keeps the connected pieces of its candidates holding at least this fraction of the largest piece "
        "(a bouquet has several blossoms; specks of stray relevancy are dropped)."))
    min_opacity: float = Field(0.05, ge=0, le=1, description="Gaussians below this opacity are ignored by queries.")
    view_max_gaussians: int = Field(10_000, ge=0, description=("The virtual view renders at most this many Gaussians (a fixed random subset, radii grown by "
        "sqrt(count / this) to cover the same area); 0 = all."))
    gripper_model: bool = Field(False, description=("Tell gripper from object by the gripper's geometry in E (the arm plugin's tool model) instead of "
        "fill_reference; captures without a tool model use fill_reference."))
    gripper_margin_m: float = Field(0.003, ge=0, description=("A Gaussian inside the tool model grown by this (m) is gripper; covers the arm's calibration error "
        "(hand-eye and kinematics) and the depth noise at the gripper."))
    part_support_px: int = Field(4, ge=0, description=("Of the pieces part_min_piece keeps, those owning at least this many pixels in "
        "part_support_views fitted views (capture resolution) stay; 0, or no capture views: part_min_piece alone."))
    part_support_views: int = Field(3, ge=1, description=(
        "part_support_px: in at least this many views (seen from more than one or two sides, not one view's artefact)."))
    support_max_views: int = Field(12, ge=1, description=(
        "part_support_px: the pieces' pixels are counted in at most this many fitted views, evenly spread."))


@dataclass
class QueryScene:
    """What a query needs of a scene. N Gaussians in E.

    means (N, 3), quats (N, 4) wxyz, scales (N, 3) linear, opacities (N,), rgb (N, 3) in [0, 1];
    clip: level -> (N, Dc) lifted CLIP features; dino (N, Dd); all float32 numpy.
    """

    means: np.ndarray
    quats: np.ndarray
    scales: np.ndarray
    opacities: np.ndarray
    rgb: np.ndarray
    clip: dict[str, np.ndarray]
    dino: np.ndarray
    #: (knn, radius) -> cached kNN graph; filled by :meth:`graph` (and by the scene loader from disk).
    graphs: dict[tuple[int, float], Any] = field(default_factory=dict)
    #: per-scene values derived once and reused by every query (row norms, the solid piece, ...)
    cache: dict[Any, Any] = field(default_factory=dict, repr=False)
    #: the FeatureBasis when ``clip`` holds compressed features (query/compress.py), else None
    clip_basis: Any = None

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def graph(self, k: int, radius: float) -> Any:
        """The kNN graph over the means, built once per (k, radius)."""
        key = (int(k), float(radius))
        if key not in self.graphs:
            self.graphs[key] = knn_graph(self.means, k, radius)
        return self.graphs[key]

    def text(self, embeddings: np.ndarray) -> np.ndarray:
        """(M, D) CLIP text embeddings in the space of ``clip`` (the same unless it is compressed)."""
        return embeddings if self.clip_basis is None else self.clip_basis.text(embeddings)

    def norms(self, name: str) -> np.ndarray:
        """(N,) float32 L2 norms of the rows of feature ``name`` ('dino' or a CLIP level), once per scene."""
        key = ("norms", name)
        if key not in self.cache:
            x = _fill_features(self, name)
            self.cache[key] = np.sqrt(np.einsum("ij,ij->i", x, x, dtype=np.float32)).astype(np.float32)
        return self.cache[key]


def _normalise(x: np.ndarray) -> np.ndarray:
    lo, hi = float(x.min()), float(x.max())
    return (x - lo) / (hi - lo) if hi > lo else np.zeros_like(x)


def _mean_direction(x: np.ndarray, norms: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Unit mean of the unit rows ``x[idx] / norms[idx]``, as one matrix-vector product (no (len(idx), D) copy)."""
    w = np.zeros(len(x), np.float32)
    w[idx] = 1.0 / norms[idx]
    return l2_normalise((w @ x).astype(np.float64))


def contrast_members(features: np.ndarray, obj_rel: np.ndarray, solid: np.ndarray, opts: TwoStageOptions,
                     norms: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """(N,) bool: Gaussians whose feature is closer to the object prototype than to the other one.

    features: (N, D) per-Gaussian DINO or CLIP features. The prototypes are the mean unit features
    of the ``solid`` Gaussians whose object relevancy (min-max normalised over ``solid``) is >=
    ``object_relevancy_min`` (object-like) or <= ``other_relevancy_max`` (other); one mean per side,
    so the few gripper Gaussians that pass the object-like bar cannot form a prototype of their own.
    Everything passes when there is nothing to contrast. Also returns a summary. norms: (N,) the rows' L2 norms when the caller
    has them cached (:meth:`QueryScene.norms`).
    """
    n = len(features)
    r = _normalise(obj_rel[solid])
    objlike, other = solid[r >= opts.object_relevancy_min], solid[r <= opts.other_relevancy_max]
    info: dict[str, Any] = {"used": False, "n_object_like": int(len(objlike)), "n_other": int(len(other))}
    if len(other) < opts.contrast_min_gaussians or len(objlike) == 0:
        info["reason"] = "too few clearly-not-object Gaussians"
        return np.ones(n, bool), info
    x = np.asarray(features, np.float32)  # no float64 copy: 100k x 512 CLIP features would be 400 MB
    if norms is None:
        norms = np.sqrt(np.einsum("ij,ij->i", x, x))  # 4x faster than np.linalg.norm here
    norms = np.maximum(norms, 1e-12)
    p_obj, p_other = _mean_direction(x, norms, objlike), _mean_direction(x, norms, other)
    info["prototype_cosine"] = float(p_obj @ p_other)
    if info["prototype_cosine"] > opts.contrast_max_cosine:
        info["reason"] = "object and not-object prototypes are alike"
        return np.ones(n, bool), info
    info["used"] = True
    # in units of the prototypes' own separation: 1 at the object prototype, -1 at the other one
    score = (x @ (p_obj - p_other).astype(np.float32)) / norms / max(1.0 - info["prototype_cosine"], 1e-6)
    return score >= opts.fill_margin, info


def _fill_features(scene: QueryScene, name: str) -> np.ndarray:
    """The per-Gaussian features a contrast_features entry names."""
    if name == "dino":
        return scene.dino
    if name not in scene.clip:
        raise GautoaoError(f"query.two_stage.contrast_features: '{name}' is neither 'dino' nor one of the scene's "
                           f"CLIP levels {sorted(scene.clip)}")
    return scene.clip[name]


def snap_seed(seed: int, means: np.ndarray, members: np.ndarray) -> int:
    """The seed itself when it is one of ``members`` (indices), else the member nearest to it in E.

    A fill that may only enter ``members`` must start on one: a seed on the wrong side of the
    criterion (a blended Gaussian where the object touches the gripper) would grow nothing."""
    if len(members) == 0 or np.isin(seed, members):
        return int(seed)
    return int(members[np.argmin(np.linalg.norm(means[members] - means[seed], axis=1))])


def text_embeddings(clip: Any, phrases: list[str], negatives: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(phrases (P, D), negatives (K, D)) embedded by a clip-family FeatureExtractor in one call, as
    :func:`.relevancy.relevancy` takes them (it normalises them itself)."""
    if not phrases or not negatives:
        raise ShapeError("text embeddings: give at least one phrase and one negative")
    emb = clip.embed_text(list(phrases) + list(negatives))
    check_shape("text embeddings", emb, (len(phrases) + len(negatives), None))
    return emb[: len(phrases)], emb[len(phrases):]


def _solid(scene: QueryScene, graph: Any, opts: TwoStageOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(keep, allowed, solid), once per scene and options: the Gaussians passing min_opacity (indices,
    and as an (N,) mask) and the solid part of the model, the largest connected piece of the graph
    among them (the held object is connected to the gripper through the grasp). Floating clumps
    (background that leaked into a few views) neither frame the virtual view nor can capture the seed."""
    key = ("solid", float(opts.min_opacity), int(opts.knn), float(opts.fill_radius_m))
    if key not in scene.cache:
        keep = np.flatnonzero(scene.opacities >= opts.min_opacity)
        if len(keep) < 3:
            raise GautoaoError("query: fewer than 3 Gaussians pass min_opacity; the scene is empty")
        allowed = np.zeros(len(scene), bool)
        allowed[keep] = True
        lab = components(graph, allowed)
        scene.cache[key] = (keep, allowed, keep[lab[keep] == np.bincount(lab[keep]).argmax()])
    return scene.cache[key]


def part_negatives(negatives: np.ndarray, q_object: np.ndarray, q_others: np.ndarray | None,
                   opts: TwoStageOptions) -> tuple[np.ndarray, list[np.ndarray]]:
    """The negatives of the stage-2 part query, as :func:`.relevancy.relevancy` takes them:
    ``(negatives (K', D), alternatives)``. The part must beat the canonical negatives and its context
    in the object: the object phrase (``object_as_negative``), the other parts' phrases (q_others
    (P, D), ``other_parts_as_negatives``), or, with both, *either* of them (two alternative sets);
    a single context joins the negatives, and without other parts the object phrase is the context."""
    neg = np.asarray(negatives, np.float32)
    context = []
    if opts.object_as_negative:
        context.append(np.asarray(q_object, np.float32).reshape(1, neg.shape[1]))
    if opts.other_parts_as_negatives and q_others is not None and len(q_others):
        context.append(np.asarray(q_others, np.float32).reshape(-1, neg.shape[1]))
    if len(context) == 1:
        return np.concatenate([neg, context[0]]), []
    return neg, context


def part_pieces(cand: np.ndarray, graph: Any, splatter: Any, scene: QueryScene, keep: np.ndarray, opts: TwoStageOptions,
                support: SupportViews | None) -> tuple[np.ndarray, dict[str, Any]]:
    """(part, info): the pieces of the candidates (indices) the part keeps: those holding
    ``part_min_piece`` of the largest piece and, when the capture views are known, supported by them in
    pixels (:mod:`.support`, ``part_support_px``)."""
    if len(cand) == 0:
        return cand, {"rule": "none"}
    labels = piece_labels(cand, graph)  # one labelling for both rules
    big = largest_component(cand, graph, opts.part_min_piece, labels=labels)
    if support is not None and opts.part_support_px > 0:
        part, info = supported_part(big, graph, splatter, scene, keep, support, opts.part_support_px,
                                    opts.part_support_views, labels=labels)
        return part, {"rule": "fraction and pixels", **info}
    return big, {"rule": "fraction"}


def query_gautoao(scene: QueryScene, splatter: Any, q_object: np.ndarray, q_part: np.ndarray, negatives: np.ndarray,
                  opts: TwoStageOptions, tool: ToolModel | None = None, q_others: np.ndarray | None = None,
                  support: SupportViews | None = None) -> QueryResult:
    """The two-stage query (see the module docstring). tool: the gripper's geometry in E, or None;
    q_others: (P, D) embeddings of the object's other known parts (stage 2's negatives), or None;
    support: the fitted capture views the part's pieces are judged in (:mod:`.support`), or None."""
    for lv in (opts.object_level, opts.part_level):
        if lv not in scene.clip:
            raise GautoaoError(f"query: the scene has no CLIP features at level '{lv}' (has {sorted(scene.clip)})")
    graph = scene.graph(opts.knn, opts.fill_radius_m)
    keep, allowed, solid = _solid(scene, graph, opts)
    lv_obj = opts.object_level
    # each level's similarities once per answer: stage 2 and the confidence derive their relevancies from them
    sims = {lv: TextSimilarities(scene.clip[lv], scene.norms(lv)) for lv in dict.fromkeys((lv_obj, opts.part_level))}
    obj_rel = sims[lv_obj].relevancy(q_object, negatives).astype(np.float32)
    r = _normalise(obj_rel[solid])
    frame = solid[r >= 0.5] if (r >= 0.5).sum() >= 3 else solid
    fg = dino_foreground(splatter, scene, obj_rel, keep, opts.view_size, frame_on=frame,
                         max_gaussians=opts.view_max_gaussians)
    score = np.where(fg.mask, fg.relevancy, -np.inf)
    v, u = np.unravel_index(int(np.argmax(score)), score.shape)
    z = float(fg.depth[v, u])
    K = fg.K
    p_cam = np.array([(u + 0.5 - K[0, 2]) / K[0, 0] * z, (v + 0.5 - K[1, 2]) / K[1, 1] * z, z])
    T_E_V = np.linalg.inv(fg.view)
    p_E = T_E_V[:3, :3] @ p_cam + T_E_V[:3, 3]
    d = row_norms(scene.means[solid] - p_E)
    near = solid[d <= max(opts.fill_radius_m, float(d.min()) + 1e-6)]
    seed = int(near[np.argmax(obj_rel[near])])
    gripper: dict[str, Any] = {"used": False}
    if tool is not None and opts.gripper_model:
        free = allowed & ~tool.inside(scene.means, opts.gripper_margin_m)
        gripper = {"used": True, "n_gripper": int((~free[solid]).sum()), "source": tool.source}
        contrast = {"used": False, "reason": "gripper model"}
        seed = snap_seed(seed, scene.means, solid[free[solid]])
        obj = flood_fill(seed, graph, scene.dino, -np.inf, free)  # geometry alone decides
    elif opts.fill_reference == "contrast":
        join = np.zeros(len(scene), bool)
        contrast = {}
        for name in opts.contrast_features:
            j, contrast[name] = contrast_members(_fill_features(scene, name), obj_rel, solid, opts, scene.norms(name))
            join |= j
        seed = snap_seed(seed, scene.means, solid[join[solid]])
        obj = flood_fill(seed, graph, scene.dino, -np.inf, allowed & join)  # membership alone decides
    else:
        contrast = {"used": False}
        obj = flood_fill(seed, graph, scene.dino, opts.fill_similarity, allowed, reference=fg.dino[v, u])
    part_neg, part_alt = part_negatives(negatives, q_object, q_others, opts)
    part_rel = sims[opts.part_level].relevancy(q_part, part_neg, alternatives=part_alt).astype(np.float32)
    norm = _normalise(part_rel[obj])
    cand = obj[norm > opts.part_threshold]
    part, pieces = part_pieces(cand, graph, splatter, scene, keep, opts, support)
    info = {"seed_E": scene.means[seed].tolist(), "dino_mask_coverage": fg.coverage, "dino_sign": fg.sign,
            "n_candidates": int(len(cand)), "n_solid": int(len(solid)), "fill": opts.fill_reference, "contrast": contrast,
            "gripper": gripper, "pieces": pieces}
    return QueryResult("gautoao", obj, part, part_rel, obj_rel, opts.part_level, seed, info, part_neg, part_alt,
                       similarities=sims)


def query_langsplat(scene: QueryScene, q_part: np.ndarray, negatives: np.ndarray, opts: TwoStageOptions) -> QueryResult:
    """LangSplat baseline: one query at the level with the highest peak relevancy, no grouping."""
    keep = np.flatnonzero(scene.opacities >= opts.min_opacity)
    rels = {lv: relevancy(scene.clip[lv], q_part, negatives).astype(np.float32) for lv in LEVELS if lv in scene.clip}
    level = max(rels, key=lambda lv: float(rels[lv][keep].max()))
    r = rels[level]
    norm = _normalise(r[keep])
    part = keep[norm > opts.part_threshold]
    return QueryResult("langsplat", keep, part, r, np.zeros(len(scene), np.float32), level,
                       info={"level_peaks": {lv: float(x[keep].max()) for lv, x in rels.items()}},
                       part_negatives=negatives)
