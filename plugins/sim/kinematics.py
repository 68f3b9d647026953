"""UR-style forward kinematics (standard Denavit-Hartenberg), numpy only.

Default parameters are the published UR3 ones (metres, radians):
d = (0.1519, 0, 0, 0.11235, 0.08535, 0.0819), a = (0, -0.24365, -0.21325, 0, 0, 0),
alpha = (pi/2, 0, 0, pi/2, -pi/2, 0). Joint 5 (wrist 3) turns about the flange z axis, joint 4
(wrist 2) tilts it. The TCP (frame E) sits ``tcp_offset`` metres along the flange z axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

UR3_D = (0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819)
UR3_A = (0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0)
UR3_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


@dataclass
class DHChain:
    """A serial chain of revolute joints: ``T_W_E(q) = prod_i DH(q_i + offset_i) @ T_flange_E``."""

    d: np.ndarray = field(default_factory=lambda: np.array(UR3_D))
    a: np.ndarray = field(default_factory=lambda: np.array(UR3_A))
    alpha: np.ndarray = field(default_factory=lambda: np.array(UR3_ALPHA))
    joint_offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    tcp_offset: float = 0.145

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_W_E (4x4 float64) for joints ``q`` (radians, (6,))."""
        q = np.asarray(q, np.float64)
        T = np.eye(4)
        for i in range(len(self.d)):
            T = T @ dh_matrix(q[i] + self.joint_offset[i], self.d[i], self.a[i], self.alpha[i])
        tool = np.eye(4)
        tool[2, 3] = self.tcp_offset
        return T @ tool

    def perturbed(self, rng: np.random.Generator, length_sigma_m: float, angle_sigma_rad: float) -> DHChain:
        """A copy with Gaussian errors on the non-zero link lengths and on every joint zero."""
        d = self.d + np.where(self.d != 0, rng.normal(0, length_sigma_m, 6), 0.0)
        a = self.a + np.where(self.a != 0, rng.normal(0, length_sigma_m, 6), 0.0)
        off = self.joint_offset + rng.normal(0, angle_sigma_rad, 6)
        return DHChain(d, a, self.alpha.copy(), off, self.tcp_offset)
