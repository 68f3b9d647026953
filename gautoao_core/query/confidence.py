"""The confidence of a part answer: the probability that its localisation is right.

Evidence, computed from what the scene knows (:func:`confidence_features`):

* ``margin``: how far the part phrase beats its rivals on the part's Gaussians: mean relevancy of
  the part phrase minus that of the best rival phrase (the object's other part names; without a
  vocabulary, the canonical negatives' tie value 0.5), at the part query's CLIP level;
* ``contrast``: how far the part stands out of the rest of its object: mean part relevancy on the
  part minus on the other object Gaussians;
* ``object``: how well the object phrase matches what the object set holds: its mean relevancy
  at the coarse level over the object Gaussians, minus the tie value 0.5 (a phrase that names
  another object falls below it);
* ``views`` and ``spread``: the view coverage of the part (:func:`view_coverage`), from the
  capture views the reconstruction was fitted on: how many views saw the part (each weighted by
  the share of the part's Gaussians in its frame, their incidence and the pixels the part covers),
  as ``log(1 + n)``, and from how many sides (1 - the length of the weighted mean of the unit view
  directions: 0 when every view looked from one side);
* ``pixels``: the part's footprint in the fitted views, ``log(1 + area)`` in pixels of the ellipse
  spanned by its two widest principal extents (+-2 standard deviations of its Gaussians' centres)
  at the views' mean distance: a thin or small part gives few pixels to hit;
* ``share``: ``log`` of the part's share of the object set's Gaussians.

The model (:class:`ConfidenceModel`, coefficients in ``confidence_model.json`` beside this module)
maps the features to the probability that a view's localisation hits (the criterion of
docs/evaluation.md), per query mode, as the product of two small logistic regressions: the
``gate``, the probability that the object phrase names the object held (a phrase naming another
object has no right answer), times the ``part`` model, the probability of a hit when it does. Each
uses the features its file lists. ``gautoao confidence collect`` gathers the records on the
simulated benchmark and ``gautoao confidence fit`` refits the coefficients (docs/evaluation.md,
"Confidence"). Agreement of the part selectors is not observable there (the
evaluation gives the labelled part), so it multiplies the calibrated probability: the share of the
configured selectors that name the chosen part (:func:`selector_agreement`; 1 with one selector).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GautoaoError
from .relevancy import CANONICAL_NEGATIVES, relevancy

#: Every feature an answer records; a model's regressions each use some of them.
FEATURES: tuple[str, ...] = ("margin", "contrast", "object", "views", "spread", "pixels", "share")
#: The model's two regressions per mode, multiplied (see the module docstring).
PARTS: tuple[str, ...] = ("gate", "part")
#: The fitted coefficients shipped with the package (``gautoao confidence fit`` rewrites it).
MODEL_FILE = Path(__file__).with_name("confidence_model.json")
#: Incidence (cosine between a Gaussian's normal and the view ray) below which a view does not see it.
MIN_INCIDENCE = 0.2
#: Pixels across the part at which a view counts fully (fewer: in proportion).
FULL_RESOLUTION_PX = 24.0


def _sigmoid(z: np.ndarray | float) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(z, -40, 40)))


def logistic(w: dict[str, float], features: dict[str, float]) -> float:
    """sigmoid(bias + sum_k w_k * feature_k) over the features ``w`` names."""
    return float(_sigmoid(w["bias"] + sum(v * float(features[k]) for k, v in w.items() if k != "bias")))


@dataclass(frozen=True)
class ConfidenceModel:
    """Per mode, p = gate(features) * part(features), each a logistic regression (:func:`logistic`)."""

    weights: dict[str, dict[str, dict[str, float]]]   # mode -> "gate" | "part" -> feature -> weight, plus "bias"
    meta: dict[str, Any]

    @classmethod
    def load(cls, path: Path = MODEL_FILE) -> ConfidenceModel:
        refit = "refit it with `gautoao confidence fit`"
        try:
            data = json.loads(Path(path).read_text())
            weights = {str(m): {str(g): {str(k): float(v) for k, v in w.items()} for g, w in parts.items()}
                       for m, parts in data["weights"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise GautoaoError(f"{path}: not a confidence model ({exc}); {refit}") from None
        for mode, parts in weights.items():
            missing = [g for g in PARTS if "bias" not in parts.get(g, {})]
            unknown = sorted({k for w in parts.values() for k in w} - {*FEATURES, "bias"})
            if missing or unknown:
                what = f"lacks the regression(s) {missing}" if missing else f"uses unknown features {unknown}"
                raise GautoaoError(f"{path}: mode '{mode}' {what} (features: {list(FEATURES)}); {refit}")
        return cls(weights, dict(data.get("meta") or {}))

    def predict(self, features: dict[str, float], mode: str) -> float:
        if mode not in self.weights:
            raise GautoaoError(f"confidence: no coefficients for mode '{mode}' (has {sorted(self.weights)})")
        w = self.weights[mode]
        return logistic(w["gate"], features) * logistic(w["part"], features)

    def logit(self, features: dict[str, float], mode: str) -> float:
        """log(p / (1 - p)) of :meth:`predict`, from the regressions' log-probabilities: it ranks
        answers where p itself rounds to 1."""
        self.predict(features, mode)  # the mode check
        w = self.weights[mode]
        z = [w[g]["bias"] + sum(v * float(features[k]) for k, v in w[g].items() if k != "bias") for g in PARTS]
        log_p = float(-np.logaddexp(0.0, -z[0]) - np.logaddexp(0.0, -z[1]))
        return log_p - float(np.log(-np.expm1(min(log_p, -1e-300))))

    def save(self, path: Path) -> None:
        from ..capture import atomic_write_json

        atomic_write_json(path, {"form": "p = gate * part, each sigmoid(bias + sum_k w_k * feature_k)",
                                 "weights": self.weights, "meta": self.meta})


_MODEL: dict[Path, ConfidenceModel] = {}


def shipped_model() -> ConfidenceModel:
    """The package's fitted model, read once."""
    if MODEL_FILE not in _MODEL:
        _MODEL[MODEL_FILE] = ConfidenceModel.load(MODEL_FILE)
    return _MODEL[MODEL_FILE]


# ----------------------------------------------------------------------------- view coverage
def gaussian_normals(quats: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(N, 3) unit axis of each Gaussian's smallest extent (its surface normal, up to sign).
    quats (N, 4) wxyz, scales (N, 3)."""
    q = quats / np.maximum(np.linalg.norm(quats, axis=1, keepdims=True), 1e-12)
    w, x, y, z = q.T
    cols = np.stack([  # the columns of the rotation matrix: its local x, y and z axes
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], 1),
        np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], 1),
        np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], 1)], 1)
    return cols[np.arange(len(q)), np.argmin(scales, axis=1)]


@dataclass(frozen=True)
class Coverage:
    """View coverage of a set of Gaussians: per view weight (V,) and unit direction (V, 3) from
    the part's centroid to the camera, in E."""

    weights: np.ndarray
    directions: np.ndarray

    @property
    def n_views(self) -> float:
        return float(self.weights.sum())

    @property
    def spread(self) -> float:
        total = self.weights.sum()
        if total <= 0:
            return 0.0
        return float(1.0 - np.linalg.norm(self.weights @ self.directions) / total)

    def features(self) -> dict[str, float]:
        return {"views": float(np.log1p(self.n_views)), "spread": self.spread}

    def add(self, other: Coverage) -> Coverage:
        return Coverage(np.concatenate([self.weights, other.weights]), np.concatenate([self.directions, other.directions]))


def part_extent(means: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) and size (m: twice the 90th-percentile distance from the centre) of Gaussians ``means`` (P, 3)."""
    centre = means.mean(0)
    return centre, 2 * float(np.percentile(np.linalg.norm(means - centre, axis=1), 90)) + 1e-4


def camera_pixels(means: np.ndarray, T: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates u, v and depth z (each (V, P)) of ``means`` (P, 3) in E seen from the poses ``T``
    (V, 4, 4; OpenCV axes); u and v are finite behind the camera too (z <= 1e-4 there)."""
    eyes = T[:, :3, 3]
    R_cw = np.transpose(T[:, :3, :3], (0, 2, 1))                                 # E -> camera rotations
    pc = np.einsum("vij,pj->vpi", R_cw, means) - np.einsum("vij,vj->vi", R_cw, eyes)[:, None]
    z = pc[..., 2]
    zs = np.where(z > 1e-4, z, 1.0)
    return K[0, 0] * pc[..., 0] / zs + K[0, 2], K[1, 1] * pc[..., 1] / zs + K[1, 2], z


def incidence(T: np.ndarray, means: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(V, P) |cos| between each Gaussian's normal and the ray from it to each pose's eye, 0 below
    :data:`MIN_INCIDENCE` (a 3D Gaussian shows both faces)."""
    rays = T[:, None, :3, 3] - means[None]
    cos = np.abs(np.einsum("vpi,pi->vp", rays, normals)) / np.maximum(np.linalg.norm(rays, axis=2), 1e-9)
    return np.where(cos >= MIN_INCIDENCE, cos, 0.0)


def resolution(T: np.ndarray, K: np.ndarray, centre: np.ndarray, size: float) -> np.ndarray:
    """(V,) min(1, pixels across a part of ``size`` at ``centre`` / :data:`FULL_RESOLUTION_PX`) per pose."""
    px = K[0, 0] * size / np.maximum(np.linalg.norm(T[:, :3, 3] - centre, axis=1), 1e-6)
    return np.minimum(1.0, px / FULL_RESOLUTION_PX)


def view_coverage(means: np.ndarray, normals: np.ndarray, T_E_C: np.ndarray, K: np.ndarray, width: int,
                  height: int) -> Coverage:
    """How well each camera pose ``T_E_C`` (V, 4, 4; OpenCV axes) sees the Gaussians at ``means``
    (P, 3) with ``normals`` (P, 3), for intrinsics K at (width, height).

    A view's weight is the mean over the Gaussians of [in front of the camera and inside the image]
    x :func:`incidence`, times :func:`resolution`. Occlusion is not modelled (no render): the gripper
    may hide a part that a view counts as seen (:mod:`.views_evidence` models it)."""
    T = np.asarray(T_E_C, np.float64).reshape(-1, 4, 4)
    if len(means) == 0 or len(T) == 0:
        return Coverage(np.zeros(len(T)), np.zeros((len(T), 3)))
    centre, size = part_extent(means)
    u, v, z = camera_pixels(means, T, K)
    inside = (z > 1e-4) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    weights = (inside * incidence(T, means, normals)).mean(1) * resolution(T, K, centre, size)
    d_centre = np.linalg.norm(T[:, :3, 3] - centre, axis=1)
    dirs = (T[:, :3, 3] - centre) / np.maximum(d_centre, 1e-9)[:, None]
    return Coverage(weights, dirs)


# ----------------------------------------------------------------------------- features
def fit_view_poses(sc: Any) -> np.ndarray:
    """(V, 4, 4) the capture views the scene was fitted on (all capture views when unknown)."""
    idx = getattr(sc, "fit_views", None)
    T = np.asarray(sc.T_E_C)
    return T if idx is None else T[[i for i in idx if 0 <= i < len(T)]]


def scene_normals(s: Any) -> np.ndarray:
    """(N, 3) :func:`gaussian_normals` of every Gaussian of the scene ``s``, computed once per scene
    when it has a ``cache`` (row by row: the same values as on any subset alone)."""
    cache = getattr(s, "cache", None)
    if cache is None:
        return gaussian_normals(s.quats, s.scales)
    if "normals" not in cache:
        cache["normals"] = gaussian_normals(s.quats, s.scales)
    return cache["normals"]


def part_coverage(sc: Any, part_set: np.ndarray, T_E_C: np.ndarray | None = None) -> Coverage:
    """:func:`view_coverage` of the part's Gaussians from ``T_E_C`` (default: the fitted views)."""
    s = sc.scene
    T = np.asarray(fit_view_poses(sc) if T_E_C is None else T_E_C, np.float64).reshape(-1, 4, 4)
    if len(T) == 0:  # no view to weigh: the normals are not needed
        normals = np.zeros((len(part_set), 3))
    elif getattr(s, "cache", None) is None:  # a bare stand-in scene: the part's own normals
        normals = gaussian_normals(s.quats[part_set], s.scales[part_set])
    else:
        normals = scene_normals(s)[part_set]
    return view_coverage(s.means[part_set].astype(np.float64), normals, T, sc.K, sc.width, sc.height)


def _rows_relevancy(res: Any, scene: Any, level: str, rows: np.ndarray, q: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """Relevancy of the Gaussians ``rows`` at ``level``: from the similarities the query kept on that level
    (``QueryResult.similarities``, query/similarities.py; equal to the product over those rows up to float32
    rounding), else computed on their features."""
    table = getattr(res, "similarities", {}).get(level)
    return relevancy(scene.clip[level][rows], q, neg) if table is None else table.relevancy(q, neg, rows=rows)


def _mean_rel(res: Any, scene: Any, level: str, rows: np.ndarray, q: np.ndarray, neg: np.ndarray) -> float:
    return float(_rows_relevancy(res, scene, level, rows, q, neg).mean()) if len(rows) else 0.5


def relevancy_features(sc: Any, res: Any, object_phrase: str, part: str) -> dict[str, float]:
    """``margin``, ``contrast`` and ``object`` (see the module docstring) of a query result."""
    from ..selection import Vocabulary

    scene = sc.scene
    rivals = list(sc.vocabulary or [])
    if rivals:
        canonical, _ = Vocabulary.build(rivals, sc.synonyms or {}).match(part)
        rivals = [r for r in rivals if r != canonical and r.lower() != part.lower()]
    emb = sc.clip.embed_text([object_phrase, part, *rivals, *CANONICAL_NEGATIVES])
    emb = scene.text(np.asarray(emb, np.float32))
    q_obj, q_part, q_rivals, neg = emb[0], emb[1], emb[2:2 + len(rivals)], emb[2 + len(rivals):]
    part_set, obj_set = res.part_set, res.object_set
    # the part and its rivals in one pass over the part's features (each column as its own call gives it)
    r_on = (_rows_relevancy(res, scene, res.level, part_set, np.concatenate([q_part[None], q_rivals]), neg)
            if len(part_set) else None)
    r_col = [0.5 if r_on is None else float(np.ascontiguousarray(r_on[:, j]).mean()) for j in range(1 + len(q_rivals))]
    r_part, r_rival = r_col[0], max(r_col[1:], default=0.5)
    in_rest = np.zeros(len(scene), bool)  # np.setdiff1d's result (sorted, unique) without its hash sort
    in_rest[obj_set] = True
    in_rest[part_set] = False
    rest = np.flatnonzero(in_rest)
    r_rest = _mean_rel(res, scene, res.level, rest, q_part, neg) if len(rest) else r_part
    obj_level = "whole" if "whole" in scene.clip else res.level
    # the object the part belongs to: GauTOAO's object set; LangSplat has none, so the part's own Gaussians
    holder = obj_set if res.mode == "gautoao" else part_set
    r_obj = _mean_rel(res, scene, obj_level, holder, q_obj, neg)
    return {"margin": r_part - r_rival, "contrast": r_part - r_rest, "object": r_obj - 0.5}


def size_features(sc: Any, res: Any) -> dict[str, float]:
    """``pixels`` and ``share`` (see the module docstring) of a query result."""
    part = sc.scene.means[res.part_set].astype(np.float64)
    T = fit_view_poses(sc)
    share = float(np.log(len(res.part_set) / max(len(res.object_set), len(res.part_set), 1)))
    if len(part) < 3 or len(T) == 0:
        return {"pixels": 0.0, "share": share}
    centre = part.mean(0)
    ev = np.clip(np.linalg.eigvalsh(np.cov((part - centre).T)), 0.0, None)  # ascending
    extent = 4.0 * np.sqrt(ev[1:])                                     # +-2 std along the two widest axes
    dist = float(np.linalg.norm(np.asarray(T)[:, :3, 3] - centre, axis=1).mean())
    area = (float(sc.K[0][0]) / max(dist, 1e-6)) ** 2 * float(extent[0] * extent[1]) * np.pi / 4
    return {"pixels": float(np.log1p(area)), "share": share}


def confidence_features(sc: Any, res: Any, object_phrase: str, part: str) -> dict[str, float]:
    """Every feature of :data:`FEATURES` for one query result on the scene context ``sc``."""
    if len(res.part_set) == 0:
        return {"margin": -0.5, "contrast": -0.5, "object": -0.5, "views": 0.0, "spread": 0.0, "pixels": 0.0,
                "share": float(np.log(1.0 / max(len(res.object_set), 1)))}
    return {**relevancy_features(sc, res, object_phrase, part), **part_coverage(sc, res.part_set).features(),
            **size_features(sc, res)}


def score(features: dict[str, float], mode: str, model: ConfidenceModel | None = None) -> float:
    """The calibrated probability (0..1) for ``features`` in query ``mode``."""
    return (model or shipped_model()).predict(features, mode)


def selector_agreement(selectors: list[tuple[str, Any]], object_phrase: str, task: str, chosen: str,
                       vocabulary: list[str] | None, synonyms: dict[str, list[str]] | None) -> float:
    """Share of ``selectors`` ((label, selector) pairs) that, asked alone, name ``chosen``
    (1.0 with fewer than two: nothing to compare). A selector that gives no valid part disagrees."""
    from ..errors import SelectionError
    from ..selection import select_part

    if len(selectors) < 2:
        return 1.0
    agree = 0
    for item in selectors:
        try:
            agree += select_part([item], object_phrase, task, vocabulary, synonyms).part == chosen
        except SelectionError:
            pass
    return agree / len(selectors)


# ----------------------------------------------------------------------------- calibration
def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-2, iterations: int = 100) -> np.ndarray:
    """Weights (D + 1,) [bias, w_1..w_D] of an L2-regularised logistic regression by Newton's
    method. X (R, D) features, y (R,) outcomes in [0, 1]; the bias is not regularised."""
    A = np.concatenate([np.ones((len(X), 1)), np.asarray(X, np.float64)], 1)
    y = np.asarray(y, np.float64)
    w = np.zeros(A.shape[1])
    reg = np.full(A.shape[1], l2 * len(A))
    reg[0] = 0.0
    for _ in range(iterations):
        p = _sigmoid(A @ w)
        grad = A.T @ (p - y) + reg * w
        H = (A * (p * (1 - p))[:, None]).T @ A + np.diag(reg) + 1e-9 * np.eye(A.shape[1])
        step = np.linalg.solve(H, grad)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return w


def fit_logistic_monotone(X: np.ndarray, y: np.ndarray, nonneg: np.ndarray, l2: float = 1e-2) -> np.ndarray:
    """:func:`fit_logistic` with the weights of the columns flagged in ``nonneg`` (D,) kept >= 0:
    while one comes out negative, the most negative such column is left out (weight 0) and the
    rest refitted, so more of that evidence never lowers the probability."""
    nonneg = np.asarray(nonneg, bool)
    free = np.ones(X.shape[1], bool)
    while True:
        w = np.zeros(X.shape[1] + 1)
        w[np.concatenate([[True], free])] = fit_logistic(X[:, free], y, l2)
        bad = np.flatnonzero(nonneg & free & (w[1:] < 0))
        if not len(bad):
            return w
        free[bad[np.argmin(w[1:][bad])]] = False


def reliability(p: np.ndarray, y: np.ndarray, bins: int = 10) -> list[dict[str, float]]:
    """Equal-width confidence bins: per non-empty bin its range, count, mean confidence, accuracy."""
    p, y = np.asarray(p, np.float64), np.asarray(y, np.float64)
    edges = np.linspace(0, 1, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    return [{"lo": float(edges[b]), "hi": float(edges[b + 1]), "n": int((which == b).sum()),
             "confidence": float(p[which == b].mean()), "accuracy": float(y[which == b].mean())}
            for b in range(bins) if (which == b).any()]


def expected_calibration_error(p: np.ndarray, y: np.ndarray, bins: int = 10) -> float:
    """ECE: the count-weighted mean |accuracy - confidence| over :func:`reliability`'s bins."""
    rows = reliability(p, y, bins)
    n = sum(r["n"] for r in rows)
    return float(sum(r["n"] * abs(r["accuracy"] - r["confidence"]) for r in rows) / n) if n else float("nan")
