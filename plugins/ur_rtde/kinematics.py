"""Forward kinematics of Universal Robots arms (the published DH parameters), numpy only.

Used to predict the TCP along a joint-space move for the workspace check. The controller's base
frame (the one ``getActualTCPPose`` uses) is the DH base frame turned 180 degrees about z; the TCP
offset from the flange is taken from the live state (``tcp_offset``), so the tool configured on the
pendant needs no option here.
"""

from __future__ import annotations

import numpy as np

#: model -> (d1, a2, a3, d4, d5, d6) in metres, from Universal Robots' DH parameter tables.
DH = {
    "ur3": (0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
    "ur3e": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    "ur5": (0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    "ur5e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "ur10": (0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
    "ur10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
}
ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
#: Controller base frame from the DH base frame: a half turn about z.
BASE_FROM_DH = np.diag([-1.0, -1.0, 1.0, 1.0])


def flange_pose(model: str, q: np.ndarray) -> np.ndarray:
    """4x4 pose of the tool flange in the controller's base frame for joints ``q`` (6,), radians."""
    d1, a2, a3, d4, d5, d6 = DH[model]
    d = (d1, 0.0, 0.0, d4, d5, d6)
    a = (0.0, a2, a3, 0.0, 0.0, 0.0)
    T = BASE_FROM_DH.copy()
    for i, th in enumerate(np.asarray(q, dtype=np.float64).reshape(6)):
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(ALPHA[i]), np.sin(ALPHA[i])
        T = T @ np.array([[ct, -st * ca, st * sa, a[i] * ct],
                          [st, ct * ca, -ct * sa, a[i] * st],
                          [0.0, sa, ca, d[i]],
                          [0.0, 0.0, 0.0, 1.0]])
    return T


def tcp_offset(model: str, q: np.ndarray, T_W_E: np.ndarray) -> np.ndarray:
    """Flange-to-TCP transform implied by the current joints and reported TCP pose."""
    F = flange_pose(model, q)
    R, t = F[:3, :3], F[:3, 3]
    inv = np.eye(4)
    inv[:3, :3], inv[:3, 3] = R.T, -R.T @ t
    return inv @ T_W_E


def tcp_path(model: str, q_from: np.ndarray, q_to: np.ndarray, offset: np.ndarray, samples: int) -> np.ndarray:
    """TCP positions (samples, 3) along the straight joint-space path q_from -> q_to (moveJ)."""
    s = np.linspace(0.0, 1.0, samples)
    qs = np.asarray(q_from)[None] + s[:, None] * (np.asarray(q_to) - np.asarray(q_from))[None]
    return np.stack([(flange_pose(model, q) @ offset)[:3, 3] for q in qs])
