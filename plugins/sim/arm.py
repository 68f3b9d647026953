"""The simulated arm (plugin ``arm: sim``): a UR3-like kinematic chain holding the sim object.

Kinematics: standard DH with the UR3 parameters (:mod:`.kinematics`) and a 2F-85-like gripper
whose TCP is ``tcp_offset_m`` beyond the flange. Wrist 3 (joint 5) spins the object about the
tool z axis; wrist 2 (joint 4) tilts that axis, so both really turn the object in front of the
camera.

Truth versus report: the world renders the object at the *true* pose, the FK of the nominal
UR3 chain, whatever the noise options. ``state().T_W_E`` reports what a real, imperfectly
calibrated setup would: the FK of a chain with seeded calibration errors (link lengths: std
``kinematic_error_mm``; joint zeros: std ``kinematic_error_deg``), composed with a fixed
hand-eye calibration error (a world-frame offset of exactly ``hand_eye_error_mm`` and
``hand_eye_error_deg`` in seeded directions; it acts on ``inv(T_W_E) @ T_W_C`` like an error in
the eye-to-hand calibration), plus optional per-reading jitter. Every error is scaled by
``noise_strength`` (0 = the reported pose is the true pose).

Motion: instantaneous for the host, but the world's simulated clock advances by the time a
trapezoidal joint profile at the given speed and acceleration would take, and the arm's clock
(world clock + ``clock_offset_s``) stamps every state. Joint limits are checked by
:meth:`gautoao_core.interfaces.Arm.move_joints` before anything moves.
"""

from __future__ import annotations

import numpy as np

from gautoao_core.geometry import make_T, rotvec_to_matrix
from gautoao_core.interfaces import Arm
from gautoao_core.types import ArmState

from . import SimArmOptions
from .kinematics import DHChain
from .scene import get_world


def _random_rotation(rng: np.random.Generator, angle_rad: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return rotvec_to_matrix(axis / np.linalg.norm(axis) * angle_rad)


def motion_time(dq: float, speed: float, acceleration: float) -> float:
    """Duration (s) of a trapezoidal (or triangular) profile over ``dq`` radians."""
    dq = abs(dq)
    if dq == 0:
        return 0.0
    t_acc = speed / acceleration
    if dq < speed * t_acc:  # never reaches full speed
        return 2.0 * np.sqrt(dq / acceleration)
    return dq / speed + t_acc


class SimArm(Arm):
    """Simulated UR3-like arm (a simulation, not a device)."""

    wrist_joint = 5

    def __init__(self, options: SimArmOptions) -> None:
        self.options = o = options
        self.world = get_world(o.world)
        #: The arm as it is (rendered) and the arm as its controller models it (reported).
        self.true_chain = DHChain(tcp_offset=o.tcp_offset_m)
        rng = np.random.default_rng([o.seed, 7])
        s = o.noise_strength
        self.reported_chain = self.true_chain.perturbed(rng, o.kinematic_error_mm * 1e-3 * s,
                                                        np.radians(o.kinematic_error_deg) * s)
        R = _random_rotation(rng, np.radians(o.hand_eye_error_deg) * s)
        t = rng.normal(size=3)
        t = t / np.linalg.norm(t) * o.hand_eye_error_mm * 1e-3 * s
        #: Fixed world-frame (hand-eye) error of the reported pose: reported = delta @ reported_chain FK.
        self.delta_W = make_T(R, t)
        self._jitter_rng = np.random.default_rng([o.seed, 11])
        self._q = np.radians(np.asarray(o.home_deg, np.float64))
        self._lower = np.radians(np.asarray(o.lower_deg, np.float64))
        self._upper = np.radians(np.asarray(o.upper_deg, np.float64))

    # ------------------------------------------------------------------ lifecycle
    def _connect(self) -> None:
        # The latest connected arm of a world is the one the camera sees.
        self.world.arm = self

    def _disconnect(self) -> None:
        if self.world.arm is self:
            self.world.arm = None

    # ------------------------------------------------------------------ Arm API
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self._lower.copy(), self._upper.copy()

    def true_T_W_E(self) -> np.ndarray:
        """Where the TCP really is (what the camera renders)."""
        return self.true_chain.fk(self._q)

    def state(self) -> ArmState:
        self.require_connected()
        o = self.options
        T = self.delta_W @ self.reported_chain.fk(self._q)
        if o.jitter_mm > 0 or o.jitter_deg > 0:
            s = o.noise_strength
            J = make_T(_random_rotation(self._jitter_rng, abs(self._jitter_rng.normal(0, np.radians(o.jitter_deg) * s))),
                       self._jitter_rng.normal(0, o.jitter_mm * 1e-3 * s, 3))
            T = T @ J
        return ArmState(T_W_E=T, joints=self._q.copy(), timestamp=self.world.clock + o.clock_offset_s)

    def _move_joints(self, q: np.ndarray, speed: float, acceleration: float) -> None:
        dq = float(np.abs(q - self._q).max())
        self.world.advance(motion_time(dq, speed, acceleration))
        self._q = q.copy()

    def tool_model(self) -> dict[str, object] | None:
        """The gripper of the world's scene, open to the held object's grasp width (None before a sim
        camera of this world exists: the arm alone does not know what it holds)."""
        from .scene import gripper_tool_model

        scene = self.world.scene
        return None if scene is None else gripper_tool_model(scene.obj.grasp_width)

    def stop(self) -> None:
        pass  # motions complete instantly on the host; nothing is ever in flight
