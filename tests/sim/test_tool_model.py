"""The sim arm's tool model: the gripper it holds the object with, as oriented boxes in E."""

import numpy as np
import pytest
from gautoao_plugins.sim.objects import OBJECT_NAMES, build_object
from gautoao_plugins.sim.scene import gripper_mesh, gripper_tool_model
from sim_helpers import make_devices

from gautoao_core.geometry import backproject, invert, transform_points
from gautoao_core.query.gripper import ToolModel


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_the_sim_tool_model_covers_the_gripper_and_not_the_object(sim_registry, name):
    obj = build_object(name)
    tool = ToolModel.from_dict(gripper_tool_model(obj.grasp_width))
    grip, _ = gripper_mesh(obj.grasp_width, 0)
    assert tool.inside(grip.vertices, 1e-9).all()
    # what the camera sees, in E: gripper pixels lie in the model, object pixels (but for a rim along
    # the pads, the margin's worth) do not
    cam, arm = make_devices(sim_registry, camera={"object": name, "world": name, "noise_strength": 0.0},
                            arm={"world": name, "noise_strength": 0.0})
    pts, labels = [], []
    with cam, arm:
        for wrist in (0.0, 90.0):
            arm.move_joints(np.radians([0.0, -70.0, -145.0, 35.0, 90.0, wrist]))
            f = cam.read()
            ok = f.depth > 0
            p_C, vu = backproject(f.depth, cam.intrinsics().K)
            T_E_C = invert(cam.last_render.T_W_E) @ cam.T_W_C()
            pts.append(transform_points(T_E_C, p_C))
            labels.append(f.labels[vu[:, 0], vu[:, 1]])
            assert ok.any()
    pts, labels = np.concatenate(pts), np.concatenate(labels)
    obj = labels >= 10
    assert tool.inside(pts, 0.003)[labels == 1].mean() > 0.99
    assert tool.inside(pts, 0.0)[obj].mean() < 0.005  # nothing the camera sees of the object is in the gripper
    grown = tool.inside(pts, 0.003)[obj].mean()  # only a rim along the pads, 3 mm wide
    assert grown < 0.1, f"{name}: {grown:.3f} of the object in the gripper grown by its margin"


def test_the_sim_arm_reports_the_gripper_of_its_world(sim_registry):
    arm = sim_registry.create("arm", "sim", {"world": "toolmodel"})
    assert arm.tool_model() is None  # no camera: the arm does not know what it holds
    sim_registry.create("camera", "sim", {"world": "toolmodel", "object": "padlock", "width": 64, "height": 48})
    assert arm.tool_model() == gripper_tool_model(build_object("padlock").grasp_width)
