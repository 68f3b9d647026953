"""Geometry of the sim camera: depth on the mesh, camera pose, labels, every part visible."""

from __future__ import annotations

import numpy as np
import pytest
from gautoao_plugins.sim.objects import OBJECT_NAMES
from sim_helpers import make_devices

from gautoao_core.geometry import T_E_C_from_arm, backproject, invert, transform_points


def _distance_scene(meshes):
    import open3d as o3d

    rs = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        tm = o3d.t.geometry.TriangleMesh()
        tm.vertex.positions = o3d.core.Tensor(m.vertices.astype(np.float32))
        tm.triangle.indices = o3d.core.Tensor(m.triangles.astype(np.int32))
        rs.add_triangles(tm)
    return rs


def _dist(rs, pts):
    import open3d as o3d

    return rs.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()


def _turn(arm, wrist_deg, tilt_deg=0.0):
    q = np.radians(np.array([0.0, -70.0, -145.0, 35.0, 90.0 + tilt_deg, wrist_deg]))
    arm.move_joints(q)


def test_backprojected_depth_lands_on_the_mesh_within_the_noise_model(sim_registry):
    cam, arm = make_devices(sim_registry, camera={"width": 320, "height": 240})
    with cam, arm:
        _turn(arm, 40.0)
        frame = cam.read()
        r = cam.last_render
        scene = cam.scene
        K, T_W_C = cam.intrinsics().K, cam.T_W_C()
    depth = frame.depth
    valid = depth > 0
    assert 0.5 < valid.mean() < 0.999  # most pixels have depth, some are holes
    pts_C, vu = backproject(depth, K)
    pts_W = transform_points(T_W_C, pts_C)
    rs = _distance_scene([scene.static, scene.dynamic.transformed(r.T_W_E)])
    dist = _dist(rs, pts_W)
    z = pts_C[:, 2]
    ray_len = np.linalg.norm(pts_C / z[:, None], axis=1)
    sigma = cam.options.depth_noise_at_1m * z ** 2
    # The error lies along the ray: the distance to the surface is at most |dz| * ray length.
    assert np.all(dist <= 6 * sigma * ray_len + 2e-4)
    assert np.mean(dist <= 3 * sigma * ray_len + 2e-4) > 0.99
    # ... and the noise really follows std = c z^2.
    dz = (depth[vu[:, 0], vu[:, 1]] - r.depth[vu[:, 0], vu[:, 1]]) / sigma
    assert 0.85 < float(np.std(dz)) < 1.15
    # Missing depth only outside range or where the sensor model drops it; labels stay complete.
    assert frame.labels is not None and (frame.labels >= 10).sum() > 200


def test_T_E_C_from_arm_and_camera_matches_the_renderers_camera_pose(sim_registry):
    cam, arm = make_devices(sim_registry, arm={"noise_strength": 0.0})
    with cam, arm:
        for wrist, tilt in ((0, 0), (70, 0), (-120, 25), (150, 25)):
            _turn(arm, wrist, tilt)
            state = arm.state()
            cam.read()
            T = T_E_C_from_arm(state.T_W_E, cam.T_W_C())
            np.testing.assert_allclose(T, cam.last_render.T_E_C, atol=1e-9)
    # With the default calibration errors the reported pose is off by mm and tenths of a degree.
    cam, arm = make_devices(sim_registry, arm={"world": "noisy"}, camera={"world": "noisy"})
    with cam, arm:
        _turn(arm, 30)
        state = arm.state()
        cam.read()
        err = invert(cam.last_render.T_E_C) @ T_E_C_from_arm(state.T_W_E, cam.T_W_C())
        trans_mm = np.linalg.norm(err[:3, 3]) * 1000
        ang_deg = np.degrees(np.arccos(np.clip((np.trace(err[:3, :3]) - 1) / 2, -1, 1)))
        assert 0.5 < trans_mm < 20 and 0.05 < ang_deg < 1.0


def test_labels_match_geometry(sim_registry):
    cam, arm = make_devices(sim_registry, camera={"noise_strength": 0.0, "width": 240, "height": 180},
                            arm={"noise_strength": 0.0})
    with cam, arm:
        _turn(arm, 100.0, 20.0)
        frame = cam.read()
        r = cam.last_render
        K = cam.intrinsics().K
        scene = cam.scene
    pts_C, vu = backproject(frame.depth, K)
    lab = frame.labels[vu[:, 0], vu[:, 1]]
    pts_E = transform_points(r.T_E_C, pts_C)
    ids = sorted(set(np.unique(lab)) - {0})
    assert 1 in ids and len([i for i in ids if i >= 10]) >= 2
    for i in ids:  # every labelled pixel lies on a triangle of its own label
        rs = _distance_scene([scene.dynamic.select({int(i)})])
        d = _dist(rs, pts_E[lab == i])
        assert np.quantile(d, 0.999) < 1e-3, f"label {i}"
    # Background pixels are not on the object (a few silhouette pixels may be close).
    d_bg = _dist(_distance_scene([scene.dynamic]), pts_E[lab == 0])
    assert np.mean(d_bg > 2e-3) > 0.999
    # The renderer's pose agrees with projecting the object's own vertices: each visible part's
    # centroid projects into its own label region's bounding box.
    for i in [i for i in ids if i >= 10]:
        m = scene.dynamic.select({int(i)})
        v = m.vertices[np.unique(m.triangles)]
        vc = transform_points(invert(r.T_E_C), v)
        uv = vc[:, :2] / vc[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        vv, uu = np.nonzero(frame.labels == i)
        inside = (uv[:, 0] >= uu.min() - 2) & (uv[:, 0] <= uu.max() + 2)
        assert inside.mean() > 0.3


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_every_object_renders_with_every_part_visible_in_some_frame(sim_registry, name):
    cam, arm = make_devices(sim_registry, camera={"object": name, "world": name, "width": 320, "height": 240})
    seen: dict[int, int] = {}
    with cam, arm:
        info = cam.ground_truth()
        for tilt in (0.0, 25.0):
            for wrist in range(-150, 151, 50):
                _turn(arm, wrist, tilt)
                f = cam.read()
                ids, counts = np.unique(f.labels, return_counts=True)
                for i, c in zip(ids, counts, strict=True):
                    seen[int(i)] = max(seen.get(int(i), 0), int(c))
    parts = info.part_names
    assert len(parts) >= 2 and len(info.tasks) >= 2
    assert {t.part for t in info.tasks} <= set(parts.values())
    for k, part in parts.items():
        assert seen.get(k, 0) >= 12, f"{name}: part {part} (label {k}) never visible (max {seen.get(k, 0)} px)"
    assert seen.get(1, 0) > 0 and seen.get(0, 0) > 0  # gripper and background in view


def test_grasp_pose_moves_the_object_in_the_gripper(sim_registry):
    view = {"noise_strength": 0.0, "position": [0.45, -0.75, 0.5], "look_at": [0.45, -0.11, 0.34]}
    a, arm_a = make_devices(sim_registry, camera={**view, "world": "g0"}, arm={"world": "g0"})
    b, arm_b = make_devices(sim_registry, camera={**view, "world": "g1", "grasp_offset_mm": [0, 0, 30],
                                                  "grasp_rpy_deg": [0, 0, 90]}, arm={"world": "g1"})
    np.testing.assert_allclose(b.scene.T_E_O[:3, 3], [0, 0, 0.03])
    np.testing.assert_allclose(b.scene.T_E_O[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    with a, arm_a, b, arm_b:
        la, lb = a.read().labels, b.read().labels
    np.testing.assert_array_equal(a.T_W_C(), b.T_W_C())  # same camera, object held differently
    free = (la < 10) & (lb < 10)                          # where neither object hides it,
    np.testing.assert_array_equal((la == 1)[free], (lb == 1)[free])  # the gripper did not move
    assert (la >= 10).any() and (lb >= 10).any() and not np.array_equal(la >= 10, lb >= 10)
