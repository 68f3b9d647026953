"""Reading and validating a capture folder (ours, or a plain nerfstudio RGB-D folder).

Paths in the JSON files must stay inside the folder; sidecar poses must agree with
``transforms.json``; every problem names the frame and the fix (:class:`~gautoao_core.findings.Findings`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaptureError
from ..findings import Findings, Problem
from ..geometry import CV_TO_GL, ORTHONORMAL_TOL, T_E_C_from_arm, rigidity_error
from ..truth import GroundTruthInfo
from ..types import Intrinsics
from .commit import committed_records
from .files import RESTORE, json_or_problem, png_size, read_png
from .layout import CONSISTENCY_TOL, LABELS_INFO, POSE_SOURCE_KEY, SIDECAR, TRANSFORMS, Capture, CaptureFrame


def _matrix(value: Any, where: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CaptureError(f"{where}: not a numeric 4x4 matrix") from None
    if T.shape == (3, 4):
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4):
        raise CaptureError(f"{where}: expected a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise CaptureError(f"{where}: contains NaN or inf")
    err = rigidity_error(T)
    if err > ORTHONORMAL_TOL:  # within it: float-precision noise, orthonormalised by Capture
        raise CaptureError(f"{where}: not a rigid transform (error {err:.2e} > {ORTHONORMAL_TOL:g}: rotation not "
                           "orthonormal, scaled, or last row not 0 0 0 1)")
    return T


def _checked_matrix(value: Any, where: str, found: Findings) -> np.ndarray | None:
    try:
        return _matrix(value, where)
    except CaptureError as exc:
        found.add(str(exc), RESTORE)
        return None


def _intrinsics(tf: dict[str, Any], where: Path) -> Intrinsics:
    try:
        w, h = int(tf["w"]), int(tf["h"])
        fx, fy, cx, cy = (float(tf[k]) for k in ("fl_x", "fl_y", "cx", "cy"))
        dist = tuple(float(tf.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2"))
    except KeyError as exc:
        raise CaptureError(f"{where}: missing camera key {exc.args[0]!r} (need fl_x, fl_y, cx, cy, w, h)") from None
    except (TypeError, ValueError) as exc:
        raise CaptureError(f"{where}: bad camera value ({exc}); fl_x, fl_y, cx, cy, w, h, k1, k2, p1, p2 "
                           "must be numbers") from None
    if w <= 0 or h <= 0 or fx <= 0 or fy <= 0 or not all(np.isfinite([fx, fy, cx, cy, *dist])):
        raise CaptureError(f"{where}: invalid intrinsics w={w} h={h} fl_x={fx} fl_y={fy} cx={cx} cy={cy} "
                           f"distortion={list(dist)}")
    return Intrinsics(w, h, fx, fy, cx, cy, dist)  # type: ignore[arg-type]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _depth_scale(root: Path, tf: dict[str, Any], sidecar: dict[str, Any] | None, found: Findings) -> float:
    """Metres per depth unit: the sidecar's ``depth_scale``, else ``depth_unit_scale_factor``."""
    if sidecar is not None and "depth_scale" in sidecar:
        value, where = sidecar["depth_scale"], f"{root / SIDECAR}: depth_scale"
    elif "depth_unit_scale_factor" in tf:
        value, where = tf["depth_unit_scale_factor"], f"{root / TRANSFORMS}: depth_unit_scale_factor"
    else:
        return 0.001
    if not _is_number(value) or not np.isfinite(value) or value <= 0:
        found.add(f"{where} is {value!r}, not a positive number of metres per depth unit",
                  "set it to the depth camera's scale (0.001 when depth PNGs hold millimetres)")
        return 0.001
    return float(value)


def _ground_truth(root: Path, found: Findings) -> GroundTruthInfo | None:
    """``labels.json`` as its model; None if absent or bad (each problem reported)."""
    path = root / LABELS_INFO
    if not path.exists():
        return None
    info = json_or_problem(path, found)
    if info is None and path.read_bytes().strip() != b"null":
        return None  # unreadable: reported
    bad = GroundTruthInfo.problems(info)
    for b in bad:
        found.add(f"{path}: {b}",
                  'see docs/capture-format.md: {"object": .., "parts": {"10": "handle"}, "synonyms": {..}, "tasks": [..]}')
    return None if bad else GroundTruthInfo.model_validate(info)


def _inside(root: Path, value: Any, where: str, found: Findings) -> Path | None:
    """``root / value`` when ``value`` is a relative path that stays in the capture, else None (reported)."""
    fix = "file paths are relative to the capture folder: put the file inside it and write e.g. images/frame_00000.png"
    if not isinstance(value, str) or not value:
        found.add(f"{where} is {value!r}, not a file path", fix)
        return None
    rel = Path(value)
    if rel.is_absolute():
        found.add(f"{where} {value!r} is an absolute path", fix)
        return None
    path = root / rel
    real_root, real = root.resolve(), path.resolve()
    if real != real_root and real_root not in real.parents:
        how = "" if ".." in rel.parts else f" through a symlink (to {real})"
        found.add(f"{where} {value!r} leads outside the capture folder{how}", fix)
        return None
    return path




def read_capture(root: str | Path, *, verify: str = "full", require_poses: bool = True) -> Capture:
    """Read and validate a capture folder (ours, or a plain nerfstudio RGB-D folder).

    verify: ``"full"`` decodes every image (catches corrupt files and labels images with ids that
    labels.json does not list), ``"header"`` checks files exist and their PNG headers give the
    right size, ``"none"`` checks the JSON only.
    require_poses: ``False`` accepts frames without ``transform_matrix`` (and sidecar entries
    without ``T_W_E``): their ``T_E_C`` is None, or ``inv(T_W_E) @ T_W_C`` when the sidecar has the
    arm pose. Only for tools that estimate poses (``gautoao capture poses``); every stage reads
    strictly.
    Raises CaptureError naming the frame and the problem.
    """
    cap = _read_capture(Path(root), verify, require_poses, Findings())
    if cap is None:  # unreachable: strict findings raise on the first problem
        raise CaptureError(f"{root}: not a readable capture folder")
    return cap


def capture_digest(root: str | Path) -> str | None:
    """SHA-256 of the capture's index files (``transforms.json``, and the sidecar when there is one):
    its frames, their files, poses and intrinsics. What says that a moved or copied capture folder
    is still the capture a run read; None when ``root`` has no ``transforms.json``."""
    import hashlib

    root = Path(root)
    if not (root / TRANSFORMS).is_file():
        return None
    h = hashlib.sha256()
    for name in (TRANSFORMS, SIDECAR):
        if (root / name).is_file():
            h.update(name.encode() + b"\0" + (root / name).read_bytes())
    return h.hexdigest()


def inspect_capture(root: str | Path, *, verify: str = "full") -> tuple[Capture | None, list[Problem]]:
    """Every problem of a capture folder (not only the first), and the capture if its header reads."""
    found = Findings(collect=True)
    cap = _read_capture(Path(root), verify, True, found)
    return cap, found.problems


def _read_capture(root: Path, verify: str, require_poses: bool, found: Findings) -> Capture | None:
    if not root.is_dir():
        found.add(f"{root}: not a capture folder (no such directory)", "give the folder that holds transforms.json")
        return None
    tf = json_or_problem(root / TRANSFORMS, found)
    if tf is None:
        return None
    if not isinstance(tf, dict) or not isinstance(tf.get("frames"), list):
        found.add(f"{root / TRANSFORMS}: expected an object with a 'frames' list", RESTORE)
        return None
    try:
        intr: Intrinsics | None = _intrinsics(tf, root / TRANSFORMS)
    except CaptureError as exc:
        found.add(str(exc), RESTORE)
        intr = None
    sidecar = json_or_problem(root / SIDECAR, found) if (root / SIDECAR).exists() else None
    if sidecar is not None and not isinstance(sidecar, dict):
        found.add(f"{root / SIDECAR}: expected an object, got {type(sidecar).__name__}", RESTORE)
        sidecar = None
    depth_scale = _depth_scale(root, tf, sidecar, found)
    T_W_C = (_checked_matrix(sidecar["T_W_C"], f"{root / SIDECAR}: T_W_C", found)
             if sidecar and "T_W_C" in sidecar else None)
    raw_frames = committed_records(root, tf["frames"], sidecar, found) if sidecar is not None else None
    ground_truth = _ground_truth(root, found)
    label_ids = ground_truth.label_ids if ground_truth is not None else None
    frames: list[CaptureFrame] = []
    names: dict[str, int] = {}
    for i, entry in enumerate(tf["frames"]):
        raw = raw_frames[i] if raw_frames is not None else None
        cf = _frame(root, i, entry, raw, T_W_C, require_poses, names, found)
        if cf is None:
            continue
        if intr is not None:
            _check_files(cf, intr, verify, f"{root.name}: frame {i} ({entry['file_path']})", label_ids, found)
        frames.append(cf)
    if not tf["frames"]:
        found.add(f"{root}: the capture has no frames", "capture again; an interrupted first frame leaves none")
    if intr is None:
        return None
    pose_source = tf.get(POSE_SOURCE_KEY)
    n_raw = len(sidecar["frames"]) if sidecar is not None and isinstance(sidecar.get("frames"), list) else 0
    return Capture(root=root, intrinsics=intr, frames=frames, depth_scale=depth_scale, T_W_C=T_W_C,
                   sidecar=sidecar, ground_truth=ground_truth,
                   pose_source=pose_source if isinstance(pose_source, dict) else None,
                   uncommitted=max(0, n_raw - len(tf["frames"])) if raw_frames is not None else 0)


def _frame(root: Path, i: int, entry: Any, raw: Any, T_W_C: np.ndarray | None, require_poses: bool,
           names: dict[str, int], found: Findings) -> CaptureFrame | None:
    """One frame from its transforms.json entry and sidecar record; None if it is unusable (reported).

    names: frame name -> index of the frames before (duplicates are refused); this one is added.
    """
    where = f"{root.name}: frame {i}"
    if not isinstance(entry, dict) or "file_path" not in entry:
        found.add(f"{where}: entry needs 'file_path' and 'transform_matrix'", RESTORE)
        return None
    if require_poses and "transform_matrix" not in entry:
        found.add(f"{where}: entry needs 'transform_matrix' (the camera pose)",
                  "a capture without poses can get them from its images: gautoao capture poses SRC --out DST")
        return None
    rgb_path = _inside(root, entry["file_path"], f"{where}: file_path", found)
    if rgb_path is None:
        return None
    where = f"{root.name}: frame {i} ({entry['file_path']})"
    paths = {key: _inside(root, entry[key], f"{where}: {key}", found) if entry.get(key) else None
             for key in ("depth_file_path", "mask_path")}
    if any(entry.get(key) and p is None for key, p in paths.items()):
        return None
    stem = rgb_path.stem
    if stem in names:
        found.add(f"{where}: frame name {stem!r} is also the name of frame {names[stem]}",
                  "give every frame its own image file name (masks, labels and features are found by name)")
        return None
    names[stem] = i
    label_rel = f"labels/{stem}.png"  # ground truth is found by the frame's name
    label_path = _inside(root, label_rel, f"{where}: labels", found) if (root / label_rel).exists() else None
    T_E_C = None
    if "transform_matrix" in entry:
        T = _checked_matrix(entry["transform_matrix"], f"{where}: transform_matrix", found)
        if T is None:
            return None
        T_E_C = T @ CV_TO_GL
    cf = CaptureFrame(index=i, name=stem, rgb_path=rgb_path, depth_path=paths["depth_file_path"], T_E_C=T_E_C,
                      mask_path=paths["mask_path"], label_path=label_path)
    if raw is None:
        return cf
    if not isinstance(raw, dict):
        found.add(f"{where}: its record in {SIDECAR} is {type(raw).__name__}, not an object", RESTORE)
        return None
    return cf if _sidecar_record(cf, raw, T_W_C, require_poses, where, found) else None


def _sidecar_record(cf: CaptureFrame, raw: dict[str, Any], T_W_C: np.ndarray | None, require_poses: bool,
                    where: str, found: Findings) -> bool:
    """Fill ``cf`` from its sidecar record; False if the record is unusable (reported)."""
    ok = True
    if raw.get("name") is not None and raw["name"] != cf.name:
        found.add(f"{where}: its record in {SIDECAR} is named {raw['name']!r}", RESTORE)
        ok = False
    if require_poses or raw.get("T_W_E") is not None:
        cf.T_W_E = _checked_matrix(raw.get("T_W_E"), f"{where}: sidecar T_W_E", found)
        ok = ok and cf.T_W_E is not None
    joints = raw.get("joints", [])
    if not isinstance(joints, list) or not all(_is_number(q) for q in joints):
        found.add(f"{where}: sidecar joints is {joints!r}, not a list of angles (radians)", RESTORE)
        ok = False
    else:
        cf.joints = np.asarray(joints, dtype=np.float64)
    for key in ("t_cam", "t_arm"):
        if raw.get(key) is not None and not _is_number(raw[key]):
            found.add(f"{where}: sidecar {key} is {raw[key]!r}, not a time in seconds", RESTORE)
            ok = False
    cf.t_cam, cf.t_arm = raw.get("t_cam"), raw.get("t_arm")
    cf.extra = {k: v for k, v in raw.items() if k not in {"T_W_E", "joints", "t_cam", "t_arm", "name"}}
    if ok and T_W_C is not None and cf.T_W_E is not None:
        expected = T_E_C_from_arm(cf.T_W_E, T_W_C)
        if cf.T_E_C is None:
            cf.T_E_C = expected
        elif np.abs(expected - cf.T_E_C).max() > CONSISTENCY_TOL:
            found.add(f"{where}: transform_matrix disagrees with inv(T_W_E) @ T_W_C from the sidecar; one of the "
                      "two files was changed", RESTORE)
            ok = False
    return ok


def _check_files(cf: CaptureFrame, intr: Intrinsics, verify: str, where: str, label_ids: set[int] | None,
                 found: Findings) -> None:
    if verify == "none":
        return
    want = (intr.width, intr.height)
    for label, path, color in (("image", cf.rgb_path, True), ("depth", cf.depth_path, False),
                               ("mask", cf.mask_path, False), ("labels", cf.label_path, False)):
        if path is None:
            continue
        if not path.is_file():
            found.add(f"{where}: {label} file {path} is missing", RESTORE)
            continue
        if verify == "full":
            try:
                img = read_png(path, color=color)
            except CaptureError:
                found.add(f"{where}: {label} file {path.name} is unreadable or corrupt", RESTORE)
                continue
            size = (img.shape[1], img.shape[0])
            if label == "depth" and img.dtype != np.uint16:
                found.add(f"{where}: depth file {path.name} is {img.dtype}, expected 16-bit PNG (millimetres)",
                          "write depth as uint16 PNG in units of depth_scale")
                continue
            if label == "labels" and label_ids is not None and size == want:
                unknown = sorted(set(np.unique(img).tolist()) - label_ids)
                if unknown:
                    found.add(f"{where}: labels file {path.name} has ids {unknown} that {LABELS_INFO} does not list "
                              f"(it lists {sorted(label_ids)})",
                              f"add them to 'parts' in {LABELS_INFO} or correct the labels image")
        else:
            size = png_size(path) or want
        if size != want:
            found.add(f"{where}: {label} file {path.name} is {size[0]}x{size[1]}, the capture is {want[0]}x{want[1]}",
                      RESTORE)


# ----------------------------------------------------------------------------- posed copy
