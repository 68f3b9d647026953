"""The Gaussian model of a fit: N Gaussians in E as float32 arrays (the 3DGS PLY parametrisation),
their initialisation on a point cloud and the activations the splatter takes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .init import InitCloud

#: Zeroth-order SH basis constant: colour = 0.5 + C0 * f_dc (the 3DGS PLY convention).
C0 = 0.28209479177387814
PARAM_NAMES = ("means", "quats", "log_scales", "logit_opacities", "sh0", "sh_rest", "normals", "specular")
#: GaussianModel field -> name in :mod:`gautoao_core.splat.strategy` (log-scales, logit-opacities).
STRATEGY_NAMES = {"means": "means", "quats": "quats", "log_scales": "scales", "logit_opacities": "opacities",
                  "sh0": "sh0", "sh_rest": "sh_rest", "normals": "normals", "specular": "specular"}
#: Initial highlight of a Gaussian under shading 'phong': strength sigmoid(-4) ~ 0.02, shininess 20.
SPECULAR_INIT = (-4.0, math.log(20.0))


@dataclass
class GaussianModel:
    """N Gaussians in E, float32 numpy arrays (the 3DGS PLY parametrisation).

    means (N, 3); quats (N, 4) wxyz (not necessarily normalised); log_scales (N, 3);
    logit_opacities (N,); sh0 (N, 3) zeroth-order SH coefficients (colour = 0.5 + C0 * sh0);
    sh_rest (N, K - 1, 3) higher-order SH coefficients, K = (degree + 1)^2 (K - 1 = 0 for degree 0).

    View-dependent colour matters here beyond specularity: the light is fixed in W while the object
    turns in E, so a surface's shading changes with the frame, and with a static camera the
    viewing direction in E is tied to the object's rotation, which SH in E can represent.
    """

    means: np.ndarray
    quats: np.ndarray
    log_scales: np.ndarray
    logit_opacities: np.ndarray
    sh0: np.ndarray
    sh_rest: np.ndarray | None = None
    #: (N, 3) surface normals in E used by the shading model (zeros = none; the PLY's nx ny nz).
    normals: np.ndarray | None = None
    #: (N, 2) Blinn-Phong highlight of shading 'phong': (logit strength, log shininess); unused otherwise.
    specular: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.means.shape[0]
        if self.sh_rest is None:
            self.sh_rest = np.zeros((n, 0, 3), np.float32)
        if self.normals is None:
            self.normals = np.zeros((n, 3), np.float32)
        if self.specular is None:
            self.specular = np.tile(np.asarray(SPECULAR_INIT, np.float32), (n, 1))

    @property
    def sh_degree(self) -> int:
        assert self.sh_rest is not None  # set by __post_init__
        return int(round(math.sqrt(self.sh_rest.shape[1] + 1))) - 1

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in PARAM_NAMES}

    def validate(self) -> GaussianModel:
        from ..types import check_shape

        n = len(self)
        for name, shape in (("means", (n, 3)), ("quats", (n, 4)), ("log_scales", (n, 3)),
                            ("logit_opacities", (n,)), ("sh0", (n, 3)), ("sh_rest", (n, None, 3)), ("normals", (n, 3)),
                            ("specular", (n, 2))):
            check_shape(f"GaussianModel.{name}", getattr(self, name), shape, np.float32)
        return self

    def torch_params(self) -> dict[str, Any]:
        import torch

        return {k: torch.from_numpy(np.ascontiguousarray(v)).clone() for k, v in self.arrays().items()}

    @classmethod
    def from_torch(cls, params: dict[str, Any]) -> GaussianModel:
        return cls(**{k: params[k].detach().cpu().numpy().astype(np.float32) for k in PARAM_NAMES})

    @classmethod
    def from_cloud(cls, cloud: InitCloud, opacity: float = 0.5, sh_degree: int = 0) -> GaussianModel:
        """Isotropic Gaussians on the fused points, scale = mean distance to the 3 nearest neighbours
        (at most ``cloud.max_scale`` where given)."""
        from scipy.spatial import cKDTree

        pts = cloud.points.astype(np.float64)
        k = min(4, len(pts))
        d, _ = cKDTree(pts).query(pts, k=k)
        dist = d[:, 1:].mean(1) if k > 1 else np.full(len(pts), cloud.voxel)
        dist = np.clip(dist, cloud.voxel * 0.1, cloud.voxel * 4)
        if cloud.max_scale is not None:
            dist = np.minimum(dist, cloud.max_scale)
        n = len(pts)
        quats = np.zeros((n, 4), np.float32)
        quats[:, 0] = 1
        return cls(cloud.points.astype(np.float32), quats, np.repeat(np.log(dist)[:, None], 3, 1).astype(np.float32),
                   np.full(n, math.log(opacity / (1 - opacity)), np.float32),
                   ((cloud.colors - 0.5) / C0).astype(np.float32), np.zeros((n, (sh_degree + 1) ** 2 - 1, 3), np.float32),
                   cloud_normals(pts, cloud.voxel))


def cloud_normals(points: np.ndarray, voxel: float) -> np.ndarray:
    """float32 (P, 3) unit normals of a point cloud (open3d PCA over neighbours; sign arbitrary)."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4 * max(voxel, 1e-4), max_nn=20))
    n = np.asarray(pc.normals, np.float32)
    if len(n) != len(points):  # pragma: no cover - open3d always returns one per point
        n = np.zeros((len(points), 3), np.float32)
    return n



def activated(params: dict[str, Any]) -> tuple[Any, Any, Any, Any]:
    """(means, quats, scales, opacities) the splatter takes, from the raw parameters."""
    import torch

    return params["means"], params["quats"], torch.exp(params["log_scales"]), torch.sigmoid(params["logit_opacities"])

