"""Camera poses on a circle about E's z axis looking at the origin (the confidence and next-view tests)."""

import numpy as np


def ring_pose(a_deg: float, radius: float = 0.4) -> np.ndarray:
    """(4, 4) T_E_C in OpenCV axes: the camera at azimuth ``a_deg`` in the xy plane, looking at the origin."""
    a = np.radians(a_deg)
    eye = radius * np.array([np.cos(a), np.sin(a), 0.0])
    z = -eye / np.linalg.norm(eye)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    T[:3, 3] = eye
    return T


def ring(n: int, start_deg: float = 0.0, stop_deg: float = 360.0, radius: float = 0.4) -> np.ndarray:
    """(n, 4, 4) poses evenly spread over [start_deg, stop_deg)."""
    return np.stack([ring_pose(a, radius) for a in np.linspace(start_deg, stop_deg, n, endpoint=False)])
