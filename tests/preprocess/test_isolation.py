from pathlib import Path

import numpy as np
import pytest

from gautoao_core.geometry import make_T
from gautoao_core.preprocess.config import IsolationOptions
from gautoao_core.preprocess.features import downsample_index, index_map
from gautoao_core.preprocess.isolation import depth_coverage, depth_window, isolate, prompts_for

# shared/ lies beside the repository checkout (DESIGN.md section 6)
APC = Path(__file__).resolve().parents[3] / "shared" / "data" / "apc-shelf-scene-0000"


def apc_depth(i: int) -> np.ndarray:
    import cv2
    d = cv2.imread(str(APC / f"frame-{i:06d}.depth.png"), cv2.IMREAD_UNCHANGED).astype(np.uint32)
    return (((d >> 3) | (d << 13)) & 0xFFFF).astype(np.float32) / 10000.0


def test_depth_coverage_known_ratios():
    depth = np.ones((10, 10), np.float32)
    depth[:3, :] = 0          # 30 missing
    depth[3, :5] = np.nan     # 5 missing
    masks = np.zeros((3, 10, 10), bool)
    masks[0] = True
    masks[1, :3] = True
    masks[2, 5:] = True
    assert np.allclose(depth_coverage(masks, depth), [0.65, 0.0, 1.0])
    assert depth_coverage(np.zeros((0, 10, 10), bool), depth).shape == (0,)


@pytest.mark.skipif(not APC.exists(), reason="shared/data/apc-shelf-scene-0000 not present")
def test_coverage_filter_on_real_realsense_depth():
    """Blocks of real RealSense depth with holes: the filter keeps exactly the blocks whose counted
    coverage reaches theta_d, and the report states R_d for each."""
    depth = apc_depth(0)
    h, w = depth.shape
    blocks = []
    for y in range(0, h, 60):
        for x in range(0, w, 80):
            m = np.zeros((h, w), bool)
            m[y:y + 60, x:x + 80] = True
            blocks.append(m)
    masks = np.stack(blocks)
    # independent count, pixel by pixel on one block's values
    counted = np.array([sum(1 for v in depth[m] if v > 0 and np.isfinite(v)) / m.sum() for m in masks])
    assert counted.min() < 0.5 < counted.max(), "the real frame is expected to have holes"
    theta = 0.5
    iso = isolate({"whole": masks, "part": masks[:0], "subpart": masks[:0]}, depth, np.ones((h, w), bool),
                  theta_d=theta, min_pixels=1, opts=IsolationOptions(min_inside=0.0))
    kept = {d.index for d in iso.decisions if d.kept}
    assert kept == set(np.flatnonzero(counted >= theta).tolist())
    assert 0 < len(kept) < len(blocks)
    for d in iso.decisions:
        assert abs(d.coverage - counted[d.index]) < 1e-9
        if not d.kept:
            assert f"R_d={counted[d.index]:.2f} < theta_d=0.50" in d.reason


def _scene():
    """Camera at E z=-0.6 looking along +z; an object disc near E origin, a far wall behind."""
    h, w = 40, 60
    K = np.array([[50.0, 0, 30], [0, 50.0, 20], [0, 0, 1]])
    T_E_C = make_T(np.eye(3), [0, 0, -0.6])
    depth = np.full((h, w), 2.0, np.float32)  # wall 1.4 m behind the object
    yy, xx = np.mgrid[:h, :w]
    obj = (xx - 30) ** 2 + (yy - 20) ** 2 < 100
    depth[obj] = 0.62
    return K, T_E_C, depth, obj


def test_depth_window_and_prompt():
    K, T_E_C, depth, obj = _scene()
    opts = IsolationOptions(center_E=[0, 0, 0.02], radius_m=0.2)
    win = depth_window(depth, K, T_E_C, opts)
    assert (win == obj).all()
    p = prompts_for(K, T_E_C, depth.shape, opts)
    assert np.allclose(p.points, [[30, 20]]) and p.point_labels.tolist() == [1]


def test_isolate_keeps_object_drops_wall_and_holey_masks():
    K, T_E_C, depth, obj = _scene()
    opts = IsolationOptions(center_E=[0, 0, 0.02], radius_m=0.2)
    win = depth_window(depth, K, T_E_C, opts)
    wall = ~obj
    holey = obj.copy()
    d = depth.copy()
    d[:, :28] = 0  # left part of the object has no depth
    left = obj & (np.arange(60)[None] < 28)
    masks = {"whole": np.stack([obj, wall]), "part": np.stack([left, obj & ~left]), "subpart": np.stack([holey])}
    iso = isolate(masks, d, win, theta_d=0.5, min_pixels=5, opts=opts)
    assert iso.kept["whole"].tolist() == [0]
    assert (iso.object_mask == obj).all()
    assert iso.kept["part"].tolist() == [1]  # the left half has R_d = 0
    reasons = {(x.level, x.index): x.reason for x in iso.decisions}
    assert "inside the object" in reasons[("whole", 1)]
    assert "R_d=0.00" in reasons[("part", 0)]


def test_index_map_smallest_mask_wins_and_downsample():
    masks = np.zeros((2, 4, 4), bool)
    masks[0] = True
    masks[1, 1:3, 1:3] = True
    m = index_map(masks)
    assert m[0, 0] == 0 and m[1, 1] == 1 and m.dtype == np.int16
    assert downsample_index(m, 2).shape == (2, 2)
    assert index_map(np.zeros((0, 3, 3), bool)).min() == -1
