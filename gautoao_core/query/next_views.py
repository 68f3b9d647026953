"""Next best views: the arm poses that would most raise an answer's confidence.

Candidates are the captured arm poses turned about the wrist: for a captured frame with joints q
and pose T_W_E, the wrist joint moved by d gives joints q + d e_wrist and the pose
T_W_E @ Rz(d), since the last joint of the arm turns the flange about E's z axis (as on UR arms
and the simulated one; :func:`check_wrist_axis` verifies it on the capture's own poses). Each
candidate within the arm's joint limits gets the camera pose T_E_C = inv(T_W_E) @ T_W_C and its
view coverage of the part (:func:`.confidence.view_coverage`: which of the part's Gaussians it
frames, at what incidence, at what resolution).

Views are chosen greedily: each time the candidate that most raises the part's known surface
(:mod:`.views_evidence`: which of the part's Gaussians each view sees past the rest of the scene,
at what incidence and resolution, with diminishing returns for surface seen already), ties to the
higher calibrated confidence. The confidence itself is not the ranking: its view features count
views (``views``) and sides (``spread``) with whatever weight the fit gave them, which may be none,
and more views of a side seen already raise ``views`` as much as views of an unseen one. Each view
records the confidence the model predicts with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GautoaoError
from .confidence import ConfidenceModel, Coverage, fit_view_poses, part_coverage, scene_normals, shipped_model
from .views_evidence import gains, known_surface, surface_evidence

VIEWS_FORMAT = "gautoao-views"
#: Below this confidence the query stage adds suggested views to the result (result.json, views.json, report).
LOW_CONFIDENCE = 0.5
#: How many views it suggests then.
REPORT_VIEWS = 6
#: Largest disagreement (rad) between a captured relative pose and a rotation about E's z axis.
WRIST_AXIS_TOL = np.radians(2.0)


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def wrist_joint(joints: np.ndarray) -> int:
    """The joint that varies most over the capture's frames (the wrist the trajectory turns)."""
    return int(np.argmax(np.ptp(np.unwrap(np.asarray(joints), axis=0), axis=0)))


def check_wrist_axis(T_W_E: np.ndarray, joints: np.ndarray, wrist: int) -> None:
    """Raise unless frames that differ only in the wrist joint differ by Rz(wrist change) in E."""
    others = np.delete(joints, wrist, axis=1)
    for i in range(len(joints)):
        for j in range(i + 1, len(joints)):
            if np.abs(others[i] - others[j]).max() > 1e-6:
                continue
            rel = np.linalg.inv(T_W_E[i]) @ T_W_E[j]
            pred = rot_z(joints[j, wrist] - joints[i, wrist])[:3, :3]
            cos = np.clip((np.trace(pred.T @ rel[:3, :3]) - 1) / 2, -1, 1)
            if np.arccos(cos) > WRIST_AXIS_TOL:
                raise GautoaoError(f"suggest-views: frames {i} and {j} differ in joint {wrist} only, but not by a "
                                   f"rotation about E's z axis ({np.degrees(np.arccos(cos)):.1f} deg off); this "
                                   "arm's wrist does not turn the flange about its z axis")
            return


@dataclass(frozen=True)
class Candidate:
    joints: np.ndarray      # (J,) radians, absolute
    T_W_E: np.ndarray       # (4, 4)
    T_E_C: np.ndarray       # (4, 4) OpenCV axes
    from_frame: int
    wrist_deg: float        # the wrist change from that frame


def candidates(T_W_E: np.ndarray, joints: np.ndarray, T_W_C: np.ndarray, limits: tuple[np.ndarray, np.ndarray],
               step_deg: float = 10.0) -> list[Candidate]:
    """Every captured pose turned about the wrist in ``step_deg`` steps over a full turn, within the
    joint ``limits`` (lower, upper; radians); one candidate per (other joints, wrist angle)."""
    wrist = wrist_joint(joints)
    check_wrist_axis(T_W_E, joints, wrist)
    lo, hi = limits
    seen: set[tuple[float, ...]] = set()
    out = []
    for i, (T, q) in enumerate(zip(T_W_E, joints, strict=True)):
        for d in np.radians(np.arange(-180.0, 180.0, step_deg)):
            qn = np.array(q, np.float64)
            qn[wrist] += d
            key = tuple(np.round(np.delete(qn, wrist), 4)) + (round(float(np.degrees(qn[wrist])) % 360.0, 1),)
            if key in seen or (qn < lo - 1e-9).any() or (qn > hi + 1e-9).any():
                continue
            seen.add(key)
            Tn = T @ rot_z(d)
            out.append(Candidate(qn, Tn, np.linalg.inv(Tn) @ T_W_C, i, float(np.degrees(d))))
    if not out:
        raise GautoaoError("suggest-views: no candidate pose lies within the arm's joint limits")
    return out


def part_evidence(sc: Any, part_set: np.ndarray, T_E_C: np.ndarray | None = None) -> np.ndarray:
    """(V, P) :func:`.views_evidence.surface_evidence` of the part's Gaussians from ``T_E_C``
    (default: the views the scene was fitted on)."""
    s = sc.scene
    T = fit_view_poses(sc) if T_E_C is None else T_E_C
    return surface_evidence(s.means, scene_normals(s), np.asarray(part_set), T, np.asarray(sc.K, np.float64),
                            int(sc.width), int(sc.height))


def suggest(sc: Any, res: Any, features: dict[str, float], cands: list[Candidate], count: int,
            model: ConfidenceModel | None = None) -> tuple[list[dict[str, Any]], float]:
    """Greedy choice of ``count`` candidates for the answer ``res`` (a QueryResult on context ``sc``)
    whose confidence features are ``features``: each time the one that most raises the part's known
    surface (:mod:`.views_evidence`) with the views so far, ties to the higher confidence.
    Returns (views, predicted confidence after all)."""
    model = model or shipped_model()
    mode = res.mode
    T_cands = np.stack([c.T_E_C for c in cands])
    cov = part_coverage(sc, res.part_set)
    each = part_coverage(sc, res.part_set, T_cands)
    evidence = part_evidence(sc, res.part_set).sum(0)
    each_ev = part_evidence(sc, res.part_set, T_cands)
    chosen: list[dict[str, Any]] = []
    left = list(range(len(cands)))
    feats = dict(features)
    for _ in range(min(count, len(cands))):
        gain = gains(evidence, each_ev[left])
        if not len(gain) or gain.max() <= 0:
            break  # no candidate sees more of the part
        trials = [cov.add(Coverage(each.weights[k:k + 1], each.directions[k:k + 1])) for k in left]
        logits = [model.logit({**feats, **t.features()}, mode) for t in trials]
        j = max(range(len(left)), key=lambda i: (round(float(gain[i]), 9), logits[i]))
        best = left[j]
        c = cands[best]
        cov, evidence = trials[j], evidence + each_ev[best]
        feats.update(cov.features())
        left.remove(best)
        chosen.append({"joints": c.joints.tolist(), "T_W_E": c.T_W_E.tolist(), "from_frame": c.from_frame,
                       "wrist_change_deg": round(c.wrist_deg, 2), "coverage_weight": round(float(each.weights[best]), 4),
                       "surface_gain": round(float(gain[j]), 4), "known_surface_after": round(known_surface(evidence), 4),
                       "confidence_after": round(model.predict(feats, mode), 4)})
    return chosen, model.predict(feats, mode)


def views_document(views: list[dict[str, Any]], **about: Any) -> dict[str, Any]:
    """The views file (`gautoao capture ... --resume --views FILE` reads ``views[i].joints``)."""
    return {"format": VIEWS_FORMAT, "version": 1, **about, "views": views}


def load_views(path: Path, n_joints: int | None = None) -> list[np.ndarray]:
    """The joint targets (radians) of a views file; GautoaoError naming the problem otherwise."""
    import json

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise GautoaoError(f"--views {path}: cannot read it as JSON ({exc}); write one with `gautoao suggest-views`") from None
    if not isinstance(data, dict) or data.get("format") != VIEWS_FORMAT or not isinstance(data.get("views"), list):
        raise GautoaoError(f"--views {path}: not a views file (format '{VIEWS_FORMAT}' with a 'views' list); "
                           "write one with `gautoao suggest-views`")
    out = []
    for k, v in enumerate(data["views"]):
        q = np.asarray(v.get("joints") if isinstance(v, dict) else None, dtype=object)
        try:
            q = q.astype(np.float64)
        except (TypeError, ValueError):
            q = np.zeros(0)
        if q.ndim != 1 or not len(q) or not np.isfinite(q).all() or (n_joints is not None and len(q) != n_joints):
            raise GautoaoError(f"--views {path}: view {k} needs 'joints', a list of "
                               f"{n_joints or 'the arm'}'s joint angles in radians")
        out.append(q)
    return out


def arm_limits(config: Any, registry: Any, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """The configured arm plugin's joint limits (its ``joint_limits()``, no connection made); a
    full turn either way when the config names no arm that can say."""
    ref = getattr(getattr(config, "capture", None), "arm", None)
    if ref is not None:
        try:
            lo, hi = ref.create(registry).joint_limits()
            return np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        except GautoaoError:
            pass  # an arm that needs its controller for its limits: the capture checks them before moving
    return np.full(n_joints, -2 * np.pi), np.full(n_joints, 2 * np.pi)


def suggest_for_answer(scene: Any, ans: Any, count: int, *, step_deg: float = 10.0) -> dict[str, Any]:
    """``count`` views for an :class:`~gautoao_core.api.Answer` on its loaded Scene, turning the
    wrist from the poses of the frames the scene was fitted on; returns the views document
    (:func:`views_document`; ``from_frame`` counts among those frames)."""
    from ..capture import read_capture

    if count < 1:
        raise GautoaoError(f"suggest-views: --count must be at least 1, got {count}")
    if scene.capture_dir is None:
        raise GautoaoError("suggest-views: the run has no capture folder (the arm poses come from it)")
    cap = read_capture(scene.capture_dir, verify="none")
    fitted = scene.context.fit_views if scene.context.fit_views is not None else range(len(cap))
    frames = [cap.frames[i] for i in fitted if 0 <= i < len(cap)]  # the poses the scene was built from
    if cap.T_W_C is None or not frames or any(f.joints is None or f.T_W_E is None for f in frames):
        raise GautoaoError(f"{scene.capture_dir}: suggest-views needs a capture with arm joints, T_W_E and T_W_C "
                           "(a capture made by `gautoao capture`)")
    joints = np.stack([np.asarray(f.joints, np.float64) for f in frames])
    T_W_E = np.stack([np.asarray(f.T_W_E, np.float64) for f in frames])
    conf = ans.query.info["confidence"]
    cands = candidates(T_W_E, joints, np.asarray(cap.T_W_C, np.float64),
                       arm_limits(scene.config, scene.registry, joints.shape[1]), step_deg)
    views, after = suggest(scene.context, ans.query, conf["features"], cands, count)
    known = known_surface(part_evidence(scene.context, ans.query.part_set).sum(0))
    return views_document(views, run=str(scene.run_dir), object=ans.object, task=ans.task, part=ans.part, mode=ans.mode,
                          confidence=round(ans.confidence, 4), predicted_confidence=round(after, 4),
                          known_surface=round(known, 4),
                          features=conf["features"], candidates=len(cands))


def suggest_for_scene(scene: Any, object_phrase: str | None, task: str, count: int, *, step_deg: float = 10.0,
                      part: str | None = None) -> dict[str, Any]:
    """Answer ``task`` on a loaded :class:`~gautoao_core.api.Scene` and :func:`suggest_for_answer`."""
    return suggest_for_answer(scene, scene.answer(object_phrase, task, part=part), count, step_deg=step_deg)


def low_confidence_views(scene: Any, ans: Any, out_dir: Path) -> dict[str, Any]:
    """For a result folder: when the answer's confidence is below :data:`LOW_CONFIDENCE`, write
    ``out_dir/views.json`` (:data:`REPORT_VIEWS` suggested views) and return the result.json entry
    ``suggested_views`` (or why there are none); else nothing."""
    from ..capture import atomic_write_json

    if ans.confidence >= LOW_CONFIDENCE:
        return {}
    try:
        doc = suggest_for_answer(scene, ans, REPORT_VIEWS)
    except GautoaoError as exc:
        return {"suggested_views": {"unavailable": str(exc)}}
    atomic_write_json(out_dir / "views.json", doc)
    return {"suggested_views": {"file": "views.json", "predicted_confidence": doc["predicted_confidence"],
                                "views": doc["views"]}}
