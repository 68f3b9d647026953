"""Test plugins for fault injection, registered through the real registry like any plugin.

camera ``flaky``: deterministic synthetic frames; reads listed in ``drop_reads`` time out (a USB
hiccup), and after ``lost_after_reads`` reads every read raises HardwareError (a pulled cable).
arm ``toy``: a UR3 by its forward kinematics (no dynamics: moves are instant); after
``disconnect_after_moves`` completed moves every call raises ArmFaultError (a lost connection),
and ``protective_stop_at_move`` makes that move end in a protective stop.
"""

from __future__ import annotations

import numpy as np
from gautoao_plugins.ur_rtde.kinematics import flange_pose
from pydantic import Field

from gautoao_core.errors import ArmFaultError, FrameTimeoutError, HardwareError
from gautoao_core.hookspec import hookimpl
from gautoao_core.interfaces import Arm, Camera
from gautoao_core.registry import ComponentSpec, PluginOptions
from gautoao_core.types import ArmState, Frame, Intrinsics

Q_HOME = np.array([0.0, -1.2, 1.4, -1.8, -1.5708, 0.0])
TCP = np.eye(4)
TCP[2, 3] = 0.12  # gripper fingertips 12 cm past the flange


class FlakyCameraOptions(PluginOptions):
    width: int = Field(40, description="Image width, px.")
    height: int = Field(30, description="Image height, px.")
    drop_reads: list[int] = Field(default_factory=list, description="0-based read numbers that time out.")
    lost_after_reads: int | None = Field(None, description="Every read after this many raises HardwareError.")


class FlakyCamera(Camera):
    def __init__(self, o: FlakyCameraOptions) -> None:
        self.o = o
        self.reads = 0

    def _connect(self) -> None: ...
    def _disconnect(self) -> None: ...

    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.o.width, self.o.height, 35.0, 35.0, self.o.width / 2, self.o.height / 2)

    def serial(self) -> str:
        return "flaky-1"

    def T_W_C(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = [[0, 0, -1], [1, 0, 0], [0, -1, 0]]  # looks along -x of the base
        T[:3, 3] = [0.9, 0.2, 0.3]
        return T

    def read(self, timeout_s: float = 5.0) -> Frame:
        self.require_connected()
        n = self.reads
        self.reads += 1
        if self.o.lost_after_reads is not None and n >= self.o.lost_after_reads:
            raise HardwareError("flaky camera: device disconnected")
        if n in self.o.drop_reads:
            raise FrameTimeoutError(f"flaky camera: read {n} timed out")
        rng = np.random.default_rng(n)
        rgb = rng.integers(0, 256, (self.o.height, self.o.width, 3), dtype=np.uint8)
        depth = (0.4 + 0.001 * rng.integers(0, 500, (self.o.height, self.o.width))).astype(np.float32)
        return Frame(rgb, depth, self.intrinsics().K, timestamp=100.0 + n / 30, serial="flaky-1")


class ToyArmOptions(PluginOptions):
    disconnect_after_moves: int | None = Field(None, description="Lose the connection after this many moves.")
    protective_stop_at_move: int | None = Field(None, description="This move (0-based) ends in a protective stop.")


#: Toy arms connected now; the board camera renders the board where the last one holds it.
CONNECTED_ARMS: list[ToyArm] = []


class ToyArm(Arm):
    def __init__(self, o: ToyArmOptions) -> None:
        self.o = o
        self.q = Q_HOME.copy()
        self.moves = 0
        self.stops = 0
        self.t = 0.0

    def _connect(self) -> None:
        CONNECTED_ARMS.append(self)

    def _disconnect(self) -> None:
        if self in CONNECTED_ARMS:
            CONNECTED_ARMS.remove(self)

    def _alive(self) -> None:
        if self.o.disconnect_after_moves is not None and self.moves >= self.o.disconnect_after_moves:
            raise ArmFaultError("toy arm: lost the connection to the robot")

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(6, -2 * np.pi), np.full(6, 2 * np.pi)

    def state(self) -> ArmState:
        self.require_connected()
        self._alive()
        self.t += 0.008
        return ArmState(flange_pose("ur3", self.q) @ TCP, self.q.copy(), self.t)

    def _move_joints(self, q: np.ndarray, speed: float, acceleration: float) -> None:
        self._alive()
        if self.o.protective_stop_at_move is not None and self.moves == self.o.protective_stop_at_move:
            self.q = 0.5 * (self.q + q)
            self.moves += 1
            raise ArmFaultError("toy arm: protective stop during the move")
        self.q = q.copy()
        self.moves += 1

    def stop(self) -> None:
        self.stops += 1
        self._alive()


# ----------------------------------------------------------------------------- calibration scene

class BoardCameraOptions(PluginOptions):
    T_W_C: list[list[float]] = Field(description="True camera pose in the base frame (4x4).")
    T_E_B: list[list[float]] = Field(description="True board pose in the gripper frame (4x4).")
    squares_x: int = Field(7, description="Board squares x.")
    squares_y: int = Field(5, description="Board squares y.")
    square_m: float = Field(0.03, description="Square side, m.")
    marker_m: float = Field(0.022, description="Marker side, m.")
    width: int = Field(1280, description="Image width, px.")
    height: int = Field(960, description="Image height, px.")
    f: float = Field(1000.0, description="Focal length, px.")
    ppm: float = Field(10000.0, description="Board texture resolution, pixels per metre.")


def render_board(board, ppm: float, K: np.ndarray, T_C_B: np.ndarray, width: int, height: int,
                 supersample: int = 4) -> np.ndarray:
    """RGB image of the board at pose T_C_B (board plane z = 0): its printed image warped by the
    plane's homography at ``supersample`` times the resolution, then box-filtered down (anti-aliased)."""
    import cv2

    sx, sy = board.getChessboardSize()
    sq = board.getSquareLength()
    tex = board.generateImage((int(round(sx * sq * ppm)), int(round(sy * sq * ppm))), marginSize=0, borderBits=1)
    # Texture pixel (u, v) has its centre at board point ((u + 0.5) / ppm, (v + 0.5) / ppm, 0).
    S = np.array([[1 / ppm, 0, 0.5 / ppm], [0, 1 / ppm, 0.5 / ppm], [0, 0, 1]])
    s = supersample
    up = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1]])  # pixel centres of the fine grid
    H = up @ K @ np.column_stack([T_C_B[:3, 0], T_C_B[:3, 1], T_C_B[:3, 3]]) @ S
    fine = cv2.warpPerspective(tex, H, (width * s, height * s), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=160)
    gray = cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA)
    return np.repeat(gray[:, :, None], 3, axis=2)


class BoardCamera(Camera):
    def __init__(self, o: BoardCameraOptions) -> None:
        import cv2

        self.o = o
        d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
        self.board = cv2.aruco.CharucoBoard((o.squares_x, o.squares_y), o.square_m, o.marker_m, d)
        self.reads = 0

    def _connect(self) -> None: ...
    def _disconnect(self) -> None: ...

    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.o.width, self.o.height, self.o.f, self.o.f, self.o.width / 2 - 0.5, self.o.height / 2 - 0.5)

    def read(self, timeout_s: float = 5.0) -> Frame:
        from gautoao_core.geometry import invert

        self.require_connected()
        arm = CONNECTED_ARMS[-1]
        T_C_B = invert(np.asarray(self.o.T_W_C)) @ arm.state().T_W_E @ np.asarray(self.o.T_E_B)
        K = self.intrinsics().K
        rgb = render_board(self.board, self.o.ppm, K, T_C_B, self.o.width, self.o.height)
        self.reads += 1
        depth = np.zeros((self.o.height, self.o.width), np.float32)
        return Frame(rgb, depth, K, timestamp=float(self.reads), serial="board-cam")


@hookimpl
def gautoao_components():
    return [ComponentSpec(kind="camera", name="flaky", options=FlakyCameraOptions, factory=FlakyCamera,
                          summary="test camera with injected faults"),
            ComponentSpec(kind="arm", name="toy", options=ToyArmOptions, factory=ToyArm,
                          summary="test arm (UR3 kinematics) with injected faults"),
            ComponentSpec(kind="camera", name="board_view", options=BoardCameraOptions, factory=BoardCamera,
                          summary="test camera rendering a ChArUco board held by the toy arm")]
