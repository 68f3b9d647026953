"""Poses in E from the arm, ICP refinement on real data, and the depth-fused initialisation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gautoao_core.capture import read_capture
from gautoao_core.geometry import invert, make_T, rotvec_to_matrix
from gautoao_core.reconstruct.config import PoseConfig
from gautoao_core.reconstruct.data import load_views
from gautoao_core.reconstruct.init import fused_cloud
from gautoao_core.reconstruct.poses import correction_of, poses_from_capture, refine_icp
from gautoao_core.reconstruct.synthetic import SPHERES

# numba warns once per process when it finds an old TBB and falls back to another threading layer
# (an environment matter, not a fault of the code under test).
pytestmark = pytest.mark.filterwarnings("ignore:.*The TBB threading layer:numba.core.errors.NumbaWarning")


def test_poses_are_inverse_arm_times_camera(tiny_capture):
    cap = read_capture(tiny_capture)
    T = poses_from_capture(cap, list(range(len(cap))))
    for i, f in enumerate(cap.frames):
        np.testing.assert_allclose(T[i], invert(f.T_W_E) @ cap.T_W_C, atol=1e-12)
        np.testing.assert_allclose(T[i], f.T_E_C, atol=1e-5)  # what transforms.json stores


def test_init_points_lie_on_the_object_and_respect_the_budget(tiny_views):
    cloud = fused_cloud(tiny_views, max_points=800)
    assert 300 < len(cloud.points) <= 800
    # Distance of every fused point to the nearest sphere surface: within a voxel (+ depth rounding).
    d = np.min([np.abs(np.linalg.norm(cloud.points - np.array(c), axis=1) - r) for c, r, _ in SPHERES], axis=0)
    assert np.percentile(d, 95) < cloud.voxel + 0.002
    # Coloured from the images: the head sphere's points are yellowish (R, G > B), not random.
    head = np.linalg.norm(cloud.points - np.array(SPHERES[0][0]), axis=1) < SPHERES[0][1] + 0.003
    c = cloud.colors[head].mean(0)
    assert c[0] > c[2] + 0.2 and c[1] > c[2] + 0.15


def test_small_captures_start_with_gaussians_a_pixel_can_see(tiny_views):
    """With fewer masked points than max_points the voxel used to fall to 1e-4 of the extent and the
    initial scales to a hundredth of a pixel, which the antialiased rasteriser renders almost
    transparent: the voxel is at least half a pixel's footprint at the median depth."""
    from gautoao_core.reconstruct.gaussians import GaussianModel

    views = tiny_views
    m = views.mask.astype(bool) & (views.depth > 0)
    footprint = float(np.median(views.depth[m])) / float(np.sqrt(views.intrinsics.K[0, 0] * views.intrinsics.K[1, 1]))
    cloud = fused_cloud(views, max_points=10 ** 6)  # every point fits: the bisection runs to its floor
    assert cloud.voxel >= 0.45 * footprint  # (the init takes the median over eroded masks)
    scales = np.exp(GaussianModel.from_cloud(cloud).log_scales)
    assert np.median(scales) > 0.1 * footprint


APC = Path(__file__).resolve().parents[3] / "shared" / "data" / "apc-shelf-scene-0000"


@pytest.fixture(scope="module")
def apc_capture(tmp_path_factory):
    if not (APC / "cam.info.txt").exists():
        pytest.skip("shared/data/apc-shelf-scene-0000 is not present")
    from gautoao_core.datasets.apc import convert_apc

    return convert_apc(APC, tmp_path_factory.mktemp("apc") / "capture")


def test_apc_conversion_poses_and_depth_are_consistent(apc_capture):
    from gautoao_core.datasets.apc import decode_depth, read_cam_info
    from gautoao_core.geometry import backproject, project, transform_points

    # Bit rotation: a raw value whose rotation is 10000 (= 1 m) decodes to 1.0.
    raw = np.array([((10000 << 3) | (10000 >> 13)) & 0xFFFF], np.uint16)
    assert decode_depth(raw)[0] == pytest.approx(1.0)
    cap = read_capture(apc_capture)
    _, c2w = read_cam_info(APC / "cam.info.txt")
    assert len(cap) == 15 and cap.T_W_C is not None and np.allclose(cap.T_W_C, np.eye(4))
    np.testing.assert_allclose(cap.frames[4].T_E_C, c2w[4], atol=1e-6)
    # Frame 0's depth, moved into E and into frame 1's camera, agrees with frame 1's depth.
    K = cap.intrinsics.K
    p0, _ = backproject(cap.load_depth(0), K, cap.load_mask(0))
    p1 = transform_points(invert(cap.frames[1].T_E_C) @ cap.frames[0].T_E_C, p0)
    uv = np.round(project(p1, K) - 0.5).astype(int)
    d1 = cap.load_depth(1)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < d1.shape[1]) & (uv[:, 1] >= 0) & (uv[:, 1] < d1.shape[0])
    z = d1[uv[ok, 1], uv[ok, 0]]
    err = np.abs(z - p1[ok, 2])[z > 0]
    assert len(err) > 10000 and np.median(err) < 0.01


def test_icp_recovers_an_injected_pose_error_on_real_depth(apc_capture):
    cap = read_capture(apc_capture)
    idx = list(range(0, 15, 2))
    views = load_views(cap, idx, downscale=4)
    T = views.T_E_C.copy()
    k = 3
    err = make_T(rotvec_to_matrix([0.0, 0.01, 0.005]), [0.006, -0.004, 0.003])
    T_bad = T.copy()
    T_bad[k] = err @ T[k]
    T_ref, report = refine_icp(views, T_bad, PoseConfig(refine="icp", icp={"max_distance_m": 0.02, "rounds": 2}))
    before = correction_of(T[k], T_bad[k])
    after = correction_of(T[k], T_ref[k])
    assert report[k].accepted and report[k].translation_mm > 3.0  # the reported correction is real
    # Camera-centre error against the dataset pose (which ICP itself corrects by ~1 deg on this
    # real scene, so rotation is not compared): most of the injected shift is removed.
    assert after[0] < 0.5 * before[0]
