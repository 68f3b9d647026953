"""The capture folder: reader, writer and validation.

Layout (docs/capture-format.md)::

    CAPTURE/
      transforms.json          nerfstudio-compatible: intrinsics + per-frame camera-to-object
                               transform (= T_E_C, OpenGL axes), file paths
      gautoao_capture.json     sidecar with the raw robot data: T_W_C, per-frame T_W_E, joints,
                               both clocks' timestamps, depth scale, serials, sources (plugins+options)
      images/frame_00000.png   RGB uint8
      depth/frame_00000.png    uint16 millimetres (value * depth_scale = metres; 0 = no reading)
      masks/frame_00000.png    optional, uint8 0/255: pixels rigid in E (object + gripper)
      labels/frame_00000.png   optional ground truth: 0 background, 1 gripper, 10+k part k
      labels.json              optional: object, description, parts, synonyms, tasks

Writes are atomic: every file is written under a temporary name and renamed. A frame's files are
written in a fixed order (its images, then the sidecar, then ``transforms.json``) and
``transforms.json`` is the commit record: a frame exists once it lists it. A crash can only leave
the next frame's image files and one sidecar record beyond the committed frames; readers ignore
both and ``CaptureWriter(..., resume=True)`` removes them and continues after the last committed
frame. Paths in the JSON files must stay inside the folder.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .errors import CaptureError
from .findings import Findings, Problem
from .geometry import CV_TO_GL, ORTHONORMAL_TOL, T_E_C_from_arm, nearest_rigid, rigidity_error
from .types import ArmState, Frame, Intrinsics

_Made = TypeVar("_Made")

TRANSFORMS = "transforms.json"
SIDECAR = "gautoao_capture.json"
LABELS_INFO = "labels.json"
#: Key of transforms.json that records where the poses of a ``gautoao capture poses`` output came from.
POSE_SOURCE_KEY = "gautoao_pose_source"
FORMAT_VERSION = 1
#: Allowed deviation from a rigid transform (rotation orthonormality, det, last row) of an estimated
#: pose written by write_posed_capture; measured poses get geometry.ORTHONORMAL_TOL (see
#: _rigid_or_refused and Capture.pose_correction).
RIGID_TOL = 1e-4


def _rigid_or_refused(T: Any, what: str) -> np.ndarray:
    """A measured pose as the writer stores it: within ORTHONORMAL_TOL of rigid (float-precision
    data, e.g. a tracker's float32 poses) it is replaced by the nearest rigid transform, so the files
    hold rigid poses; beyond it the pose is refused."""
    M = np.asarray(T, dtype=np.float64)
    err = rigidity_error(M)
    if err > ORTHONORMAL_TOL:
        raise CaptureError(f"{what} is not a rigid transform (error {err:.2e} > {ORTHONORMAL_TOL:g}): {M.tolist()}")
    return M if err <= 1e-12 else nearest_rigid(M)[0]
#: Allowed disagreement between transforms.json and inv(T_W_E) @ T_W_C from the sidecar (m / unitless).
CONSISTENCY_TOL = 1e-5


# ----------------------------------------------------------------------------- atomic file I/O
def atomic_write_bytes(path: Path, data: bytes, *, durable: bool = True) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename.

    ``durable`` also fsyncs before the rename (survives power loss: used for captured data);
    derived files that a stage can recompute skip it, which is much faster. The file gets the mode
    a plain ``open()`` would give it (0666 & ~umask): mkstemp's 0600 would keep a report or a
    capture from being shared or served.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    # O_EXCL: never opens an existing file or a planted symlink; the kernel applies the umask to
    # 0666, as for open(path, "wb")
    tmp, fd = hidden_sibling(path, lambda p: os.open(p, flags, 0o666))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def hidden_sibling(path: Path, create: Callable[[str], _Made]) -> tuple[str, _Made]:
    """``create(name)`` for a fresh hidden name ``.<path.name>.<random>.tmp`` beside ``path``;
    ``create`` must raise FileExistsError when the name is taken (then another is tried)."""
    for _ in range(100):
        name = str(path.parent / f".{path.name}.{os.urandom(6).hex()}.tmp")
        try:
            return name, create(name)
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path} after 100 tries")


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 HxW, uint8 HxWx3 (RGB) or uint16 HxW image."""
    import cv2

    img = image
    if img.ndim == 3:
        img = np.ascontiguousarray(img[:, :, ::-1])  # OpenCV writes BGR
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise CaptureError(f"could not encode a {image.dtype} {image.shape} image as PNG")
    return buf.tobytes()


def atomic_write_png(path: Path, image: np.ndarray) -> None:
    atomic_write_bytes(path, encode_png(image))


def read_png(path: Path, *, color: bool) -> np.ndarray:
    """Read a PNG: RGB uint8 HxWx3 when ``color``, else the stored single channel unchanged."""
    import cv2

    flag = cv2.IMREAD_COLOR if color else cv2.IMREAD_UNCHANGED
    img = cv2.imread(str(path), flag)
    if img is None:
        raise CaptureError(f"{path}: unreadable or corrupt image file")
    if color:
        return np.ascontiguousarray(img[:, :, ::-1])
    if img.ndim == 3:
        img = img[:, :, 0]
    return img


def png_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG header without decoding; None if not a PNG."""
    with open(path, "rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(w), int(h)


def depth_to_png(depth_m: np.ndarray, depth_scale: float = 0.001) -> np.ndarray:
    """float32 metres (0/NaN = none) -> uint16 units of ``depth_scale``; out-of-range -> 0."""
    d = np.nan_to_num(depth_m.astype(np.float64), nan=0.0) / depth_scale
    d = np.where((d > 0) & (d < 65535.5), np.round(d), 0)
    return d.astype(np.uint16)


def depth_from_png(raw: np.ndarray, depth_scale: float = 0.001) -> np.ndarray:
    """uint16 depth units -> float32 metres (0 stays 0 = no reading)."""
    return (raw.astype(np.float32) * np.float32(depth_scale)).astype(np.float32)


# ----------------------------------------------------------------------------- data model
@dataclass
class CaptureFrame:
    """One frame of a capture: file paths (absolute), poses and timestamps.

    T_E_C: 4x4 camera pose in the object/end-effector frame, OpenCV axes; None only for a frame
    without a pose, read with ``read_capture(..., require_poses=False)``.
    T_W_E, joints, t_cam, t_arm: from the sidecar (None for plain nerfstudio folders).
    """

    index: int
    name: str
    rgb_path: Path
    depth_path: Path | None
    T_E_C: np.ndarray | None
    mask_path: Path | None = None
    label_path: Path | None = None
    T_W_E: np.ndarray | None = None
    joints: np.ndarray | None = None
    t_cam: float | None = None
    t_arm: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Capture:
    """A validated capture folder. Images load lazily with the ``load_*`` methods."""

    root: Path
    intrinsics: Intrinsics
    frames: list[CaptureFrame]
    depth_scale: float = 0.001
    T_W_C: np.ndarray | None = None
    sidecar: dict[str, Any] | None = None
    labels_info: dict[str, Any] | None = None
    #: ``transforms.json[POSE_SOURCE_KEY]`` of a capture posed by ``gautoao capture poses`` (its poses
    #: are in the estimator's object frame, not E), else None.
    pose_source: dict[str, Any] | None = None
    #: Largest entry change made by re-orthonormalising the poses (0: all were rigid); set on creation.
    pose_correction: float = 0.0
    #: Sidecar records beyond the committed frames (0, or 1 after a crash between the two JSON
    #: writes of a frame); they are not frames, and ``--resume`` removes them.
    uncommitted: int = 0

    def __post_init__(self) -> None:
        # Poses within ORTHONORMAL_TOL (float-precision data) become exactly rigid here, after the
        # reader compared them as stored, so downstream code may invert them by transposing.
        def fix(T: np.ndarray | None) -> np.ndarray | None:
            if T is None or rigidity_error(T) <= 1e-12:  # rigid to double precision: kept bit for bit
                return T
            out, change = nearest_rigid(T)
            self.pose_correction = max(self.pose_correction, change)
            return out

        self.T_W_C = fix(self.T_W_C)
        for f in self.frames:
            f.T_E_C, f.T_W_E = fix(f.T_E_C), fix(f.T_W_E)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def has_arm_poses(self) -> bool:
        return self.sidecar is not None

    @property
    def has_poses(self) -> bool:
        """Every frame has a camera pose (always true for a capture read with require_poses=True)."""
        return all(f.T_E_C is not None for f in self.frames)

    def load_rgb(self, i: int) -> np.ndarray:
        return read_png(self.frames[i].rgb_path, color=True)

    def load_depth(self, i: int) -> np.ndarray:
        """float32 metres HxW (0 = no reading); zeros if the frame has no depth file."""
        p = self.frames[i].depth_path
        if p is None:
            return np.zeros((self.intrinsics.height, self.intrinsics.width), np.float32)
        return depth_from_png(read_png(p, color=False), self.depth_scale)

    def load_mask(self, i: int) -> np.ndarray | None:
        p = self.frames[i].mask_path
        return None if p is None else read_png(p, color=False) > 127

    def load_labels(self, i: int) -> np.ndarray | None:
        p = self.frames[i].label_path
        return None if p is None else read_png(p, color=False).astype(np.uint8)

    def load_frame(self, i: int) -> Frame:
        """The frame as a camera would deliver it (used by the replay camera)."""
        f = self.frames[i]
        return Frame(rgb=self.load_rgb(i), depth=self.load_depth(i), K=self.intrinsics.K,
                     timestamp=float(f.t_cam or 0.0),
                     serial=str((self.sidecar or {}).get("camera_serial", "")), labels=self.load_labels(i))


# ----------------------------------------------------------------------------- writer
def frame_name(index: int) -> str:
    return f"frame_{index:05d}"


class CaptureWriter:
    """Writes a capture folder frame by frame, atomically.

    intrinsics: colour-stream intrinsics; T_W_C: 4x4 static camera pose in the robot base frame;
    sources: plugins and options used (stored in the sidecar); labels_info: the ``labels.json``
    content when ground-truth labels are written; start_joints: the arm's joints when the capture
    began (the capture loop plans its poses from them; a resumed capture keeps the stored ones).
    ``resume=True`` reopens an existing capture (its intrinsics and T_W_C must match), repairs what
    an interrupted write left (see :meth:`write_frame`) and continues after its last committed frame.
    """

    def __init__(self, root: str | Path, intrinsics: Intrinsics, T_W_C: np.ndarray, *,
                 depth_scale: float = 0.001, camera_serial: str = "", arm_serial: str = "",
                 sources: dict[str, Any] | None = None, labels_info: dict[str, Any] | None = None,
                 start_joints: Any = None, resume: bool = False) -> None:
        self.root = Path(root)
        self.intrinsics = intrinsics
        self.T_W_C = _rigid_or_refused(T_W_C, "T_W_C")
        self.depth_scale = depth_scale
        self._frames_tf: list[dict[str, Any]] = []
        self._frames_raw: list[dict[str, Any]] = []
        self.start_joints = None if start_joints is None else np.asarray(start_joints, float).tolist()
        exists = (self.root / SIDECAR).exists() or (self.root / TRANSFORMS).exists()
        if exists and not resume:
            raise CaptureError(f"{self.root} already holds a capture; use --resume to continue it "
                               "or choose another output folder")
        if exists:
            self._reopen()
        else:
            self.root.mkdir(parents=True, exist_ok=True)
        if resume:
            _discard_uncommitted(self.root, frame_name(self.n_frames))
        self._meta = {
            "format": "gautoao-capture", "version": FORMAT_VERSION, "T_W_C": self.T_W_C.tolist(),
            "depth_scale": depth_scale, "camera_serial": camera_serial, "arm_serial": arm_serial,
            "sources": sources or {},
        }
        if self.start_joints is not None:
            self._meta["start_joints"] = self.start_joints
        if labels_info is not None:
            atomic_write_json(self.root / LABELS_INFO, labels_info)
        self._labels = labels_info is not None or (self.root / LABELS_INFO).exists()
        self._commit(self._frames_tf, self._frames_raw)

    def _reopen(self) -> None:
        tf_frames, raw_frames, meta = committed_frames(self.root)
        if tf_frames:  # frames to keep: they must be sound and from this camera
            cap = read_capture(self.root, verify="header")
            if cap.sidecar is None or cap.T_W_C is None:
                raise CaptureError(f"{self.root}: cannot resume a capture without its sidecar {SIDECAR}")
            if cap.intrinsics != self.intrinsics:
                raise CaptureError(f"{self.root}: cannot resume, the camera intrinsics differ from the existing "
                                   f"capture ({cap.intrinsics} vs {self.intrinsics})")
            if np.abs(cap.T_W_C - self.T_W_C).max() > 1e-9:
                raise CaptureError(f"{self.root}: cannot resume, T_W_C differs from the existing capture")
        if meta.get("start_joints") is not None:
            self.start_joints = meta["start_joints"]
        self._frames_tf, self._frames_raw = tf_frames, raw_frames

    @property
    def n_frames(self) -> int:
        """Frames committed (listed in transforms.json)."""
        return len(self._frames_tf)

    def frame_records(self) -> list[dict[str, Any]]:
        """The sidecar entries of the frames written so far (copies)."""
        return [dict(f) for f in self._frames_raw]

    def completed_targets(self) -> set[int]:
        """``target`` values of the frames written so far (the capture loop's pose indices)."""
        return {int(f["target"]) for f in self._frames_raw if "target" in f}

    def write_frame(self, frame: Frame, arm: ArmState, *, mask: np.ndarray | None = None,
                    extra: dict[str, Any] | None = None) -> int:
        """Write one frame and commit it. Returns its index.

        Order: the image files (rgb, depth, mask, labels; each atomic), then the sidecar with the
        frame's record, then ``transforms.json`` listing the frame: the commit record. Until that
        last rename the frame does not exist; a crash before it leaves at most image files of the
        next frame name and one sidecar record beyond the committed frames, which readers ignore
        and ``resume=True`` removes.
        """
        frame.validate()
        h, w = frame.rgb.shape[:2]
        if (w, h) != (self.intrinsics.width, self.intrinsics.height):
            raise CaptureError(f"frame is {w}x{h}, the capture is {self.intrinsics.width}x{self.intrinsics.height}")
        T_W_E = _rigid_or_refused(arm.T_W_E, "arm pose T_W_E")
        idx = self.n_frames
        name = frame_name(idx)
        atomic_write_png(self.root / "images" / f"{name}.png", frame.rgb)
        atomic_write_png(self.root / "depth" / f"{name}.png", depth_to_png(frame.depth, self.depth_scale))
        entry: dict[str, Any] = {"file_path": f"images/{name}.png", "depth_file_path": f"depth/{name}.png"}
        if mask is not None:
            atomic_write_png(self.root / "masks" / f"{name}.png", (mask.astype(np.uint8) * 255))
            entry["mask_path"] = f"masks/{name}.png"
        if frame.labels is not None:
            atomic_write_png(self.root / "labels" / f"{name}.png", frame.labels)
        T_E_C = T_E_C_from_arm(T_W_E, self.T_W_C)
        entry["transform_matrix"] = (T_E_C @ CV_TO_GL).tolist()
        raw = {"name": name, "T_W_E": T_W_E.tolist(), "joints": np.asarray(arm.joints, float).tolist(),
               "t_cam": float(frame.timestamp), "t_arm": float(arm.timestamp), **(extra or {})}
        self._commit(self._frames_tf + [entry], self._frames_raw + [raw])
        return idx

    def _commit(self, frames_tf: list[dict[str, Any]], frames_raw: list[dict[str, Any]]) -> None:
        """Write the sidecar, then transforms.json (the commit record); the lists count once both are written."""
        k = self.intrinsics
        tf = {"camera_model": "OPENCV", "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy, "w": k.width,
              "h": k.height, "k1": k.distortion[0], "k2": k.distortion[1], "p1": k.distortion[2],
              "p2": k.distortion[3], "depth_unit_scale_factor": self.depth_scale, "frames": frames_tf}
        atomic_write_json(self.root / SIDECAR, {**self._meta, "frames": frames_raw})
        atomic_write_json(self.root / TRANSFORMS, tf)
        self._frames_tf, self._frames_raw = frames_tf, frames_raw


#: Folders that hold one PNG per frame.
FRAME_FOLDERS = ("images", "depth", "masks", "labels")


def _discard_uncommitted(root: Path, next_name: str) -> None:
    """Remove what an interrupted write can leave: the next frame's image files and the temporary
    files of atomic_write_bytes (``.NAME.*.tmp``) of the capture's own files."""
    for name in (SIDECAR, TRANSFORMS, LABELS_INFO):
        for tmp in root.glob(f".{name}.*.tmp"):
            tmp.unlink(missing_ok=True)
    for folder in (root / d for d in FRAME_FOLDERS):
        if folder.is_dir():
            (folder / f"{next_name}.png").unlink(missing_ok=True)
            for tmp in folder.glob(".frame_*.png.*.tmp"):
                tmp.unlink(missing_ok=True)


# ----------------------------------------------------------------------------- reader
_RESTORE = "restore the file from the original capture (copy it again) or re-capture"


def _load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise CaptureError(f"{path} is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CaptureError(f"{path}: not valid JSON ({exc})") from None


def json_or_problem(path: Path, found: Findings, fix: str = _RESTORE) -> Any:
    """The parsed JSON file, or None after reporting why it does not read (missing, not JSON)."""
    try:
        return _load_json(path)
    except CaptureError as exc:
        found.add(str(exc), fix)
        return None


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
        found.add(str(exc), _RESTORE)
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


def _labels_info(root: Path, found: Findings) -> dict[str, Any] | None:
    """``labels.json`` checked for the shape the stages read; None if absent or bad (reported)."""
    path = root / LABELS_INFO
    if not path.exists():
        return None
    info = json_or_problem(path, found)
    fix = 'see docs/capture-format.md: {"object": .., "parts": {"10": "handle"}, "synonyms": {..}, "tasks": [..]}'
    if not isinstance(info, dict):
        if info is not None or path.read_bytes().strip() == b"null":
            found.add(f"{path}: expected an object, got {type(info).__name__}", fix)
        return None
    bad: list[str] = []
    parts = info.get("parts", {})
    if not isinstance(parts, dict):
        bad.append(f"'parts' must be an object {{id: name}}, got {type(parts).__name__}")
    else:
        bad += [f"'parts' key {k!r} is not an integer label id" for k in parts if not str(k).isdigit()]
        bad += [f"'parts' {k!r} names no part ({v!r})" for k, v in parts.items() if not isinstance(v, str)]
    synonyms = info.get("synonyms", {})
    if not isinstance(synonyms, dict) or not all(
            isinstance(v, list) and all(isinstance(x, str) for x in v) for v in synonyms.values()):
        bad.append("'synonyms' must be an object {part: [names]}")
    tasks = info.get("tasks", [])
    if not isinstance(tasks, list) or not all(
            isinstance(t, dict) and isinstance(t.get("task"), str) and isinstance(t.get("part"), str) for t in tasks):
        bad.append("'tasks' must be a list of {task: .., part: ..}")
    bad += [f"'{k}' must be text" for k in ("object", "description") if k in info and not isinstance(info[k], str)]
    for b in bad:
        found.add(f"{path}: {b}", fix)
    return None if bad else info


def _committed_records(root: Path, tf_frames: list[Any], sidecar: dict[str, Any], found: Findings) -> list[Any] | None:
    """The sidecar records of the frames ``transforms.json`` lists (the commit record).

    A frame's sidecar record is written before transforms.json, so a crash between the two leaves
    exactly one record beyond the committed frames, named as the next frame: it is not part of the
    capture (``--resume`` rewrites the sidecar without it). Any other difference is an error.
    """
    raw = sidecar.get("frames")
    n = len(tf_frames)
    if isinstance(raw, list) and len(raw) == n + 1 and isinstance(raw[-1], dict) and raw[-1].get("name") == frame_name(n):
        return raw[:n]
    if not isinstance(raw, list) or len(raw) != n:
        m = len(raw) if isinstance(raw, list) else "no"
        found.add(f"{root}: {TRANSFORMS} lists {n} frames but {SIDECAR} has {m}; the capture was edited by hand "
                  "or is from two runs", _RESTORE)
        return None
    return raw


def committed_frames(root: str | Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """(transforms.json frames, their sidecar records, the sidecar's other keys) as last committed.

    For a capture being resumed: what a crash can leave (a sidecar record beyond the committed
    frames; a sidecar before the first transforms.json) reads as the last commit. Raises
    CaptureError for anything else that does not fit together.
    """
    root = Path(root)
    found = Findings()
    sidecar = _load_json(root / SIDECAR) if (root / SIDECAR).exists() else {}
    tf = _load_json(root / TRANSFORMS) if (root / TRANSFORMS).exists() else {"frames": []}
    if not isinstance(sidecar, dict) or not isinstance(tf, dict) or not isinstance(tf.get("frames"), list):
        raise CaptureError(f"{root}: {SIDECAR} or {TRANSFORMS} is not a capture file (expected objects with "
                           f"a 'frames' list); {_RESTORE}")
    raw = _committed_records(root, tf["frames"], sidecar, found) if sidecar else []
    return list(tf["frames"]), list(raw or []), {k: v for k, v in sidecar.items() if k != "frames"}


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


def _label_ids(labels_info: dict[str, Any] | None) -> set[int] | None:
    """Label ids a labels image may hold: background, gripper and the parts of labels.json."""
    if labels_info is None:
        return None
    return {0, 1} | {int(k) for k in labels_info.get("parts", {})}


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
        found.add(f"{root / TRANSFORMS}: expected an object with a 'frames' list", _RESTORE)
        return None
    try:
        intr: Intrinsics | None = _intrinsics(tf, root / TRANSFORMS)
    except CaptureError as exc:
        found.add(str(exc), _RESTORE)
        intr = None
    sidecar = json_or_problem(root / SIDECAR, found) if (root / SIDECAR).exists() else None
    if sidecar is not None and not isinstance(sidecar, dict):
        found.add(f"{root / SIDECAR}: expected an object, got {type(sidecar).__name__}", _RESTORE)
        sidecar = None
    depth_scale = _depth_scale(root, tf, sidecar, found)
    T_W_C = (_checked_matrix(sidecar["T_W_C"], f"{root / SIDECAR}: T_W_C", found)
             if sidecar and "T_W_C" in sidecar else None)
    raw_frames = _committed_records(root, tf["frames"], sidecar, found) if sidecar is not None else None
    labels_info = _labels_info(root, found)
    label_ids = _label_ids(labels_info)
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
                   sidecar=sidecar, labels_info=labels_info,
                   pose_source=pose_source if isinstance(pose_source, dict) else None,
                   uncommitted=max(0, n_raw - len(tf["frames"])) if raw_frames is not None else 0)


def _frame(root: Path, i: int, entry: Any, raw: Any, T_W_C: np.ndarray | None, require_poses: bool,
           names: dict[str, int], found: Findings) -> CaptureFrame | None:
    """One frame from its transforms.json entry and sidecar record; None if it is unusable (reported).

    names: frame name -> index of the frames before (duplicates are refused); this one is added.
    """
    where = f"{root.name}: frame {i}"
    if not isinstance(entry, dict) or "file_path" not in entry:
        found.add(f"{where}: entry needs 'file_path' and 'transform_matrix'", _RESTORE)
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
        found.add(f"{where}: its record in {SIDECAR} is {type(raw).__name__}, not an object", _RESTORE)
        return None
    return cf if _sidecar_record(cf, raw, T_W_C, require_poses, where, found) else None


def _sidecar_record(cf: CaptureFrame, raw: dict[str, Any], T_W_C: np.ndarray | None, require_poses: bool,
                    where: str, found: Findings) -> bool:
    """Fill ``cf`` from its sidecar record; False if the record is unusable (reported)."""
    ok = True
    if raw.get("name") is not None and raw["name"] != cf.name:
        found.add(f"{where}: its record in {SIDECAR} is named {raw['name']!r}", _RESTORE)
        ok = False
    if require_poses or raw.get("T_W_E") is not None:
        cf.T_W_E = _checked_matrix(raw.get("T_W_E"), f"{where}: sidecar T_W_E", found)
        ok = ok and cf.T_W_E is not None
    joints = raw.get("joints", [])
    if not isinstance(joints, list) or not all(_is_number(q) for q in joints):
        found.add(f"{where}: sidecar joints is {joints!r}, not a list of angles (radians)", _RESTORE)
        ok = False
    else:
        cf.joints = np.asarray(joints, dtype=np.float64)
    for key in ("t_cam", "t_arm"):
        if raw.get(key) is not None and not _is_number(raw[key]):
            found.add(f"{where}: sidecar {key} is {raw[key]!r}, not a time in seconds", _RESTORE)
            ok = False
    cf.t_cam, cf.t_arm = raw.get("t_cam"), raw.get("t_arm")
    cf.extra = {k: v for k, v in raw.items() if k not in {"T_W_E", "joints", "t_cam", "t_arm", "name"}}
    if ok and T_W_C is not None and cf.T_W_E is not None:
        expected = T_E_C_from_arm(cf.T_W_E, T_W_C)
        if cf.T_E_C is None:
            cf.T_E_C = expected
        elif np.abs(expected - cf.T_E_C).max() > CONSISTENCY_TOL:
            found.add(f"{where}: transform_matrix disagrees with inv(T_W_E) @ T_W_C from the sidecar; one of the "
                      "two files was changed", _RESTORE)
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
            found.add(f"{where}: {label} file {path} is missing", _RESTORE)
            continue
        if verify == "full":
            try:
                img = read_png(path, color=color)
            except CaptureError:
                found.add(f"{where}: {label} file {path.name} is unreadable or corrupt", _RESTORE)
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
                      _RESTORE)


# ----------------------------------------------------------------------------- posed copy


def require_new_output(dst: str | Path) -> None:
    """Raise CaptureError unless ``dst`` is absent or an empty folder (outputs never overwrite)."""
    dst = Path(dst)
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise CaptureError(f"{dst} already exists and is not empty; choose a new output folder "
                           "(the source capture is never overwritten)")


def write_posed_capture(src: Capture, T_E_C: np.ndarray, keep: np.ndarray, dst: str | Path,
                        pose_source: dict[str, Any]) -> Path:
    """Write a new complete capture at ``dst``: the frames of ``src`` where ``keep`` is true, with
    the camera poses ``T_E_C`` (float64 (V, 4, 4), OpenCV axes, one per frame of ``src``).

    Image, depth, mask and label files are copied (``src`` is never modified) and the frames keep
    their names and every other key of their ``transforms.json`` entry. ``pose_source`` (JSON-able:
    estimator, options, report) is stored under ``transforms.json[POSE_SOURCE_KEY]``. The source
    sidecar is not carried over: its arm data, if any, would contradict the new poses.
    Everything is written into a hidden temporary folder beside ``dst``, read back strictly and only
    then renamed to ``dst``, so a failure leaves no partial capture. Raises CaptureError when
    ``dst`` exists and is not an empty folder, or is inside ``src``.
    """
    import shutil

    dst = Path(dst)
    V = len(src.frames)
    T_E_C = np.asarray(T_E_C, dtype=np.float64)
    keep = np.asarray(keep, dtype=bool)
    if T_E_C.shape != (V, 4, 4) or keep.shape != (V,):
        raise CaptureError(f"write_posed_capture: expected poses ({V}, 4, 4) and keep ({V},), got "
                           f"{T_E_C.shape} and {keep.shape}")
    if not keep.any():
        raise CaptureError("write_posed_capture: no frame to write")
    require_new_output(dst)
    src_root, dst_abs = src.root.resolve(), dst.resolve()
    if dst_abs == src_root or src_root in dst_abs.parents:
        raise CaptureError(f"{dst} is inside the source capture {src.root}; write the output elsewhere")
    tf_src = _load_json(src.root / TRANSFORMS)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(hidden_sibling(dst, lambda p: os.mkdir(p, 0o777))[0])  # umask applies (mkdtemp's is 0700)
    try:
        frames_out = []
        for i, f in enumerate(src.frames):
            if not keep[i]:
                continue
            where = f"{src.root.name}: frame {i} ({f.name})"
            if rigidity_error(T_E_C[i]) > RIGID_TOL:
                raise CaptureError(f"{where}: the estimated pose is not a rigid transform")
            entry = dict(tf_src["frames"][i])
            for key in ("file_path", "depth_file_path", "mask_path"):
                if entry.get(key):
                    _copy_into(src.root, tmp, entry[key])
            if f.label_path is not None:
                _copy_into(src.root, tmp, str(f.label_path.relative_to(src.root)))
            entry["transform_matrix"] = (T_E_C[i] @ CV_TO_GL).tolist()
            frames_out.append(entry)
        if (src.root / LABELS_INFO).exists():
            shutil.copy2(src.root / LABELS_INFO, tmp / LABELS_INFO)
        tf = {k: v for k, v in tf_src.items() if k not in ("frames", POSE_SOURCE_KEY)}
        tf["depth_unit_scale_factor"] = src.depth_scale  # the sidecar's value when the source had one
        tf[POSE_SOURCE_KEY] = pose_source
        tf["frames"] = frames_out
        atomic_write_json(tmp / TRANSFORMS, tf)
        read_capture(tmp, verify="header")  # what we wrote must pass the strict reader
        if dst.exists():
            dst.rmdir()  # empty (checked above)
        os.rename(tmp, dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dst


def _copy_into(src_root: Path, dst_root: Path, rel: str) -> None:
    import shutil

    rel_path = Path(rel)
    if rel_path.is_absolute() or ".." in rel_path.parts:
        raise CaptureError(f"{src_root}: file path {rel!r} leaves the capture folder; it cannot be copied")
    target = dst_root / rel_path
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src_root / rel_path, target)
