"""Eye-to-hand calibration: the static camera's pose T_W_C from a ChArUco board held by the gripper.

Procedure: the arm visits a set of poses (joint offsets of the wrist joints around its start pose);
at each steady pose a frame is grabbed, the board is detected (``cv2.aruco.CharucoDetector``) and its
pose in the camera T_C_B solved with ``cv2.solvePnP``. With the arm poses T_W_E, the unknown
camera pose X = T_W_C satisfies ``T_W_E(i) @ T_E_B = X @ T_C_B(i)`` for one fixed board pose T_E_B.
OpenCV's hand-eye solver handles the eye-in-hand case (camera on the gripper); the static-camera
case is the same problem with the robot poses inverted: passing base->gripper (inv T_W_E) where it
expects gripper->base makes its answer camera->base, i.e. T_W_C.

Residuals: with X found, every view implies a board pose in the gripper, ``inv(T_W_E) @ X @ T_C_B``;
they must agree. The rotation residual of a view is the angle between its implied board pose and
their mean; the translation residual is the distance between the board origins. T_W_C is saved only
when the RMS residuals are under the configured thresholds.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .errors import ConfigError, GautoaoError
from .geometry import invert, make_T, rigidity_error
from .logs import get_logger

log = get_logger(__name__)

CALIBRATION_FORMAT = "gautoao-calibration"

HandEyeMethod = Literal["tsai", "park", "horaud", "andreff", "daniilidis"]


class CalibrationError(GautoaoError):
    """Calibration failed (too few board views, residuals over threshold). Nothing was saved."""


class BoardOptions(BaseModel):
    """The ChArUco board (print it flat, measure the printed square)."""

    model_config = ConfigDict(extra="forbid")

    squares_x: int = Field(7, ge=3, description="Chessboard squares along x.")
    squares_y: int = Field(5, ge=3, description="Chessboard squares along y.")
    square_m: float = Field(0.03, gt=0, description="Printed square side, metres (measure it).")
    marker_m: float = Field(0.022, gt=0, description="Printed ArUco marker side, metres.")
    dictionary: str = Field("DICT_5X5_100", description="cv2.aruco predefined dictionary name.")
    legacy_pattern: bool = Field(False, description="Boards made with OpenCV < 4.6 (even rows start with a marker).")


class CalibrationOptions(BaseModel):
    """How the poses are visited and when the result is accepted."""

    model_config = ConfigDict(extra="forbid")

    board: BoardOptions = Field(default_factory=BoardOptions, description="The ChArUco board.")
    joints: list[int] = Field([3, 4, 5], description="Joints varied around the start pose (UR wrist 1, 2, 3).")
    offsets_deg: list[list[float]] = Field(
        default_factory=lambda: [[float(v) for v in o] for o in (
            (0, 0, 0), (12, 0, 0), (-12, 0, 0), (0, 15, 0), (0, -15, 0), (0, 0, 35), (0, 0, -35), (10, 10, 20),
            (-10, 10, -20), (10, -10, -30), (-10, -10, 30), (6, -14, 50), (-6, 14, -50))],
        description="Poses to visit: one offset per joint in `joints`, degrees, from the start pose.")
    method: HandEyeMethod = Field("park", description="cv2.calibrateHandEye method.")
    min_views: int = Field(6, ge=3, description="Fewest views with a detected board needed to solve.")
    min_corners: int = Field(8, ge=4, description="Fewest ChArUco corners for a view to count.")
    max_rotation_deg: float = Field(0.5, gt=0, description="Largest accepted RMS rotation residual, degrees.")
    max_translation_mm: float = Field(3.0, gt=0, description="Largest accepted RMS translation residual, mm.")


# ----------------------------------------------------------------------------- board
def make_board(o: BoardOptions) -> Any:
    import cv2

    name = o.dictionary if o.dictionary.startswith("DICT_") else f"DICT_{o.dictionary}"
    if not hasattr(cv2.aruco, name):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise ConfigError(f"board.dictionary: unknown ArUco dictionary {o.dictionary!r}; valid: {', '.join(known)}")
    if o.marker_m >= o.square_m:
        raise ConfigError("board.marker_m must be smaller than board.square_m")
    board = cv2.aruco.CharucoBoard((o.squares_x, o.squares_y), o.square_m, o.marker_m,
                                   cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)))
    board.setLegacyPattern(o.legacy_pattern)
    return board


@dataclass
class BoardView:
    """The board seen in one image: T_C_B 4x4 (board in camera), corners used, RMS reprojection (px)."""

    T_C_B: np.ndarray
    n_corners: int
    reproj_px: float


def detect_board(rgb: np.ndarray, K: np.ndarray, dist: np.ndarray | tuple[float, ...], board: Any,
                 min_corners: int = 8) -> BoardView | None:
    """Detect the ChArUco board in an RGB uint8 HxWx3 image and solve its pose; None if not found."""
    import cv2

    gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ids is None or len(ids) < min_corners:
        return None
    obj, img = board.matchImagePoints(corners, ids)
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))
    R, _ = cv2.Rodrigues(rvec)
    return BoardView(make_T(R, tvec.reshape(3)), int(len(ids)), err)


# ----------------------------------------------------------------------------- solver
@dataclass
class HandEyeResult:
    """T_W_C and T_E_B (4x4) with per-view residuals (degrees, millimetres)."""

    T_W_C: np.ndarray
    T_E_B: np.ndarray
    rot_res_deg: np.ndarray
    trans_res_mm: np.ndarray
    method: str
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def rot_rms_deg(self) -> float:
        return float(np.sqrt(np.mean(self.rot_res_deg ** 2)))

    @property
    def trans_rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.trans_res_mm ** 2)))


def _mean_rotation(Rs: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations (N, 3, 3): the nearest rotation to their average."""
    U, _, Vt = np.linalg.svd(Rs.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def board_in_gripper(T_W_E: list[np.ndarray], T_C_B: list[np.ndarray], T_W_C: np.ndarray) -> np.ndarray:
    """The board pose in E implied by each view, (N, 4, 4): inv(T_W_E) @ T_W_C @ T_C_B."""
    return np.stack([invert(a) @ T_W_C @ b for a, b in zip(T_W_E, T_C_B, strict=True)])


def solve_eye_to_hand(T_W_E: list[np.ndarray], T_C_B: list[np.ndarray], method: str = "park") -> HandEyeResult:
    """Static camera: T_W_C from arm poses T_W_E(i) and board poses T_C_B(i) (each 4x4, N >= 3)."""
    import cv2

    if len(T_W_E) != len(T_C_B) or len(T_W_E) < 3:
        raise CalibrationError(f"hand-eye needs at least 3 views with both poses, got {len(T_W_E)}")
    flag = {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK, "horaud": cv2.CALIB_HAND_EYE_HORAUD,
            "andreff": cv2.CALIB_HAND_EYE_ANDREFF, "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}[method]
    base2gripper = [invert(np.asarray(T, dtype=np.float64)) for T in T_W_E]  # inverted: eye-to-hand
    R, t = cv2.calibrateHandEye([T[:3, :3] for T in base2gripper], [T[:3, 3].reshape(3, 1) for T in base2gripper],
                                [T[:3, :3] for T in T_C_B], [T[:3, 3].reshape(3, 1) for T in T_C_B], method=flag)
    T_W_C = make_T(R, np.asarray(t).reshape(3))
    if rigidity_error(T_W_C) > 1e-6 or not np.all(np.isfinite(T_W_C)):
        raise CalibrationError("the hand-eye solver gave no valid rotation; vary the wrist rotations more")
    boards = board_in_gripper(T_W_E, T_C_B, T_W_C)
    R_mean = _mean_rotation(boards[:, :3, :3])
    t_mean = boards[:, :3, 3].mean(axis=0)
    rot = np.array([_angle_deg(R_mean.T @ B[:3, :3]) for B in boards])
    trans = np.linalg.norm(boards[:, :3, 3] - t_mean, axis=1) * 1000.0
    return HandEyeResult(T_W_C, make_T(R_mean, t_mean), rot, trans, method)


def rotation_spread_deg(T_W_E: list[np.ndarray]) -> float:
    """Largest rotation between any arm pose and the first: too little makes hand-eye ill-posed."""
    R0 = T_W_E[0][:3, :3]
    return max(_angle_deg(R0.T @ T[:3, :3]) for T in T_W_E)


# ----------------------------------------------------------------------------- files
def save_calibration(path: str | Path, result: HandEyeResult, *, views: int, board: BoardOptions,
                     camera_serial: str = "", extra: dict[str, Any] | None = None) -> None:
    from .capture import atomic_write_json

    atomic_write_json(Path(path), {
        "format": CALIBRATION_FORMAT, "T_W_C": result.T_W_C.tolist(), "T_E_B": result.T_E_B.tolist(),
        "method": result.method, "views": views,
        "residuals": {"rotation_rms_deg": result.rot_rms_deg, "translation_rms_mm": result.trans_rms_mm,
                      "rotation_max_deg": float(result.rot_res_deg.max()),
                      "translation_max_mm": float(result.trans_res_mm.max())},
        "board": board.model_dump(), "camera_serial": camera_serial,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **(extra or {})})


def load_T_W_C(path: str | Path) -> np.ndarray:
    """T_W_C from a calibration.json written by `gautoao calibrate` (ConfigError if unusable)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"capture.T_W_C_file: {p} does not exist; run `gautoao calibrate` first") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"capture.T_W_C_file: {p} is not a readable calibration file ({exc})") from None
    if not isinstance(data, dict) or "T_W_C" not in data:
        raise ConfigError(f"capture.T_W_C_file: {p} has no T_W_C entry")
    try:
        T = np.asarray(data["T_W_C"], dtype=np.float64)
    except (TypeError, ValueError):
        T = np.zeros(0)  # not a matrix of numbers ("garbage", ragged rows, nested objects)
    if T.shape != (4, 4) or not np.isfinite(T).all() or rigidity_error(T) > 1e-4:
        raise ConfigError(f"capture.T_W_C_file: {p}: T_W_C is not a rigid 4x4 transform")
    return T


# ----------------------------------------------------------------------------- procedure
@dataclass
class CalibrationRun:
    result: HandEyeResult | None
    views: list[dict[str, Any]]
    accepted: bool
    messages: list[str]


def run_calibration(camera: Any, arm: Any, opts: CalibrationOptions, loop: Any, *,
                    images_dir: Path | None = None, dry_run: bool = False) -> CalibrationRun:
    """Visit the poses with connected devices, detect the board, solve. Returns to the start pose.

    ``dry_run`` (the arm only prints its motions): the poses are checked and visited, nothing is
    solved (``result`` is None).
    """
    from .acquisition import _grab, _safe_stop, _wait_steady

    board = make_board(opts.board)
    if any(len(o) != len(opts.joints) for o in opts.offsets_deg):
        raise ConfigError(f"offsets_deg: every offset needs {len(opts.joints)} values (one per joint in {opts.joints})")
    intr = camera.intrinsics()
    K, dist = intr.K, np.asarray(intr.distortion, dtype=np.float64)
    q0 = np.asarray(arm.state().joints, dtype=np.float64)
    targets = []
    for off in opts.offsets_deg:
        q = q0.copy()
        q[opts.joints] += np.radians(off)
        targets.append(q)
    for k, q in enumerate(targets):  # every pose checked before anything moves
        try:
            arm.check_target(q)
        except GautoaoError as exc:
            raise type(exc)(f"calibration pose {k} is not reachable: {exc}; reduce offsets_deg") from None
    T_W_E: list[np.ndarray] = []
    T_C_B: list[np.ndarray] = []
    views: list[dict[str, Any]] = []
    try:
        for k, q in enumerate(targets):
            arm.move_joints(q, loop.speed, loop.acceleration)
            state, t_pose = _wait_steady(arm, loop)
            frame, _ = _grab(camera, t_pose, loop)
            if images_dir is not None:
                from .capture import atomic_write_png

                atomic_write_png(images_dir / f"calib_{k:02d}.png", frame.rgb)
            view = detect_board(frame.rgb, K, dist, board, opts.min_corners)
            rec: dict[str, Any] = {"pose": k, "T_W_E": state.T_W_E.tolist(), "detected": view is not None}
            if view is not None:
                T_W_E.append(np.asarray(state.T_W_E, dtype=np.float64))
                T_C_B.append(view.T_C_B)
                rec.update(T_C_B=view.T_C_B.tolist(), corners=view.n_corners, reproj_px=view.reproj_px)
                log.info(f"pose {k}: board found, {view.n_corners} corners, reprojection {view.reproj_px:.2f} px")
            else:
                log.info(f"pose {k}: no board (fewer than {opts.min_corners} corners)")
            views.append(rec)
        arm.move_joints(q0, loop.speed, loop.acceleration)
    except BaseException:
        _safe_stop(arm)
        raise
    msgs: list[str] = []
    if dry_run:
        return CalibrationRun(None, views, False, [f"dry run: {len(targets)} poses planned and checked, "
                                                   "no calibration computed"])
    if len(T_W_E) < opts.min_views:
        raise CalibrationError(f"the board was found in {len(T_W_E)} of {len(targets)} views, need {opts.min_views}; "
                               "check that it is in view and lit at the start pose, and the board options "
                               "(squares, dictionary) match the print")
    spread = rotation_spread_deg(T_W_E)
    if spread < 10.0:
        msgs.append(f"warning: the arm poses differ by only {spread:.1f} deg; larger offsets give a better fit")
    result = solve_eye_to_hand(T_W_E, T_C_B, opts.method)
    for rec, r, tr in zip([v for v in views if v["detected"]], result.rot_res_deg, result.trans_res_mm, strict=True):
        rec.update(rot_res_deg=float(r), trans_res_mm=float(tr))
    accepted = result.rot_rms_deg <= opts.max_rotation_deg and result.trans_rms_mm <= opts.max_translation_mm
    return CalibrationRun(result, views, accepted, msgs)

