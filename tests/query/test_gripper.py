"""The gripper's known geometry (the tool model) separates gripper from object in the two-stage query."""

import numpy as np
import pytest
from test_engine import _knife_scene

from gautoao_core.query.engine import TwoStageOptions, query_gautoao
from gautoao_core.query.gripper import ToolModel, ToolModelError, tool_from_sidecar
from gautoao_core.registry import load_registry


def _rz(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


def test_inside_an_oriented_box_with_a_margin():
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rz(30.0), [0.1, 0.0, 0.0]
    tool = ToolModel.from_dict({"boxes": [{"T_E_B": T.tolist(), "size": [0.04, 0.01, 0.02]}]})
    along, across = T[:3, 0], T[:3, 1]  # the box's own x (4 cm) and y (1 cm) in E
    c = T[:3, 3]
    pts = np.stack([c + 0.019 * along, c + 0.021 * along, c + 0.006 * across, c + 0.004 * across])
    assert tool.inside(pts, 0.0).tolist() == [True, False, False, True]
    assert tool.inside(pts, 0.0015).tolist() == [True, True, True, True]
    assert ToolModel.from_dict(tool.to_dict()).inside(pts, 0.0).tolist() == [True, False, False, True]


def test_the_pads_inner_faces_are_gripper_within_the_margin():
    """Two pads 10 mm apart and the grasp gap between them: the gap's middle is what the fingers hold,
    a point on a pad's inner face (seen where the pad is wider than the held object) is gripper."""
    pad = lambda x: {"T_E_B": [[1, 0, 0, x], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "size": [0.005, 0.02, 0.03]}  # noqa: E731
    tool = ToolModel.from_dict({"boxes": [pad(-0.0075), pad(0.0075)],
                                "grasp": [{"T_E_B": np.eye(4).tolist(), "size": [0.01, 0.02, 0.03]}]})
    pts = np.array([[0.0, 0.0, 0.0], [0.0045, 0.008, 0.0], [-0.0049, 0.0, 0.01], [0.0015, 0.0, 0.0], [0.009, 0.0, 0.0]])
    assert tool.inside(pts, 0.003).tolist() == [False, True, True, False, True]
    assert tool.inside(pts, 0.0).tolist() == [False, False, False, False, True]


def test_malformed_tool_models_are_refused():
    with pytest.raises(ToolModelError, match="T_E_B"):
        ToolModel.from_dict({"boxes": [{"size": [1, 1, 1]}]})
    with pytest.raises(ToolModelError, match="positive"):
        ToolModel.from_dict({"boxes": [{"T_E_B": np.eye(4).tolist(), "size": [0.01, 0, 0.01]}]})
    with pytest.raises(ToolModelError, match="frame"):
        ToolModel.from_dict({"frame": "W", "boxes": []})
    assert tool_from_sidecar({"sources": {}}) is None and tool_from_sidecar(None) is None


def test_the_gripper_model_keeps_what_the_fingers_hold():
    """Where the handle touches the gripper both its DINO and its finest CLIP features are the gripper's:
    no feature contrast keeps it, the gripper's geometry does."""
    splatter = load_registry().create("splatter", "cpu")
    scene, label, protos, c = _knife_scene()
    contact = (label == 1) & (scene.means[:, 2] < 0.06)
    rng = np.random.default_rng(11)
    scene.dino[contact] = protos[2] + rng.normal(0, 0.05, (contact.sum(), 4))
    scene.clip["subpart"][contact] = c["gripper"] + rng.normal(0, 0.05, (contact.sum(), len(c["gripper"])))
    neg = np.stack([c[k] for k in ("object", "things", "stuff", "texture")])
    # the synthetic gripper block: x +-3 cm, y +-1 cm, z -2..3 cm
    T = np.eye(4)
    T[2, 3] = 0.005
    tool = ToolModel.from_dict({"boxes": [{"T_E_B": T.tolist(), "size": [0.06, 0.02, 0.05]}], "source": "test"})
    member = lambda res: np.isin(np.arange(len(label)), res.object_set)  # noqa: E731
    by_looks = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions())
    by_shape = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions(gripper_model=True), tool=tool)
    held = contact & (scene.means[:, 2] > 0.033)  # outside the model grown by its 3 mm margin
    assert member(by_looks)[held].mean() < 0.05
    assert member(by_shape)[held].mean() > 0.95 and member(by_shape)[label == 0].mean() > 0.95
    assert member(by_shape)[label == 2].mean() < 0.01
    assert by_shape.info["gripper"]["used"] and not by_looks.info["gripper"]["used"]
    off = query_gautoao(scene, splatter, c["rod"], c["shaft"], neg, TwoStageOptions(), tool=tool)  # the default
    assert np.array_equal(off.object_set, by_looks.object_set)
