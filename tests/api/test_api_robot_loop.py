"""examples/robot_loop.py on the simulated world: capture, build, answer, pre-grasp pose."""

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def _check_pre_grasp(res, standoff=0.10):
    a, plan = res.answer, res.plan
    part_W = a.T_W_O[:3, 3]
    # above the part: the approach axis points up (base +z) and is one of the part's own axes
    assert plan.approach[2] > 0.5
    assert np.max(np.abs(a.T_W_O[:3, :3].T @ plan.approach)) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(plan.T_W_target[:3, 3], part_W + standoff * plan.approach, atol=1e-9)
    assert plan.T_W_target[2, 3] - part_W[2] > 0.5 * standoff
    # the target asks for the orientation the tool had when the answer was asked
    np.testing.assert_allclose(plan.T_W_target[:3, :3], res.T_W_E_before[:3, :3])
    # joints reach it (model) and lie within the arm's limits
    assert plan.residual_m < 1e-3
    lo, hi = res.arm.joint_limits()
    assert np.all(plan.joints >= lo) and np.all(plan.joints <= hi)


def test_dry_run_plans_a_sane_pre_grasp_and_does_not_move(dry_loop, arm_moves):
    res, run = dry_loop
    assert (run / "scene" / "point_cloud.ply").exists() and not (run / "results").exists()  # no query stage
    assert res.answer.part == "blossoms" and res.answer.T_W_O is not None  # demo: 'enjoy it'
    _check_pre_grasp(res)
    assert not res.executed
    assert not [q for arm, q in arm_moves if arm is res.arm]  # the loop's arm got no motion command
    np.testing.assert_array_equal(res.joints_after, res.joints_before)


def test_execute_moves_the_arm_to_the_plan(dry_loop, robot_loop_module, arm_moves, tiny_overrides):
    _, run = dry_loop
    args = robot_loop_module.parse_args(["--out", str(run), "--skip-build", "--execute", "--task", "put it into the vase",
                                         *tiny_overrides])
    res = robot_loop_module.robot_loop(args)
    assert res.executed and res.answer.part == "stems"
    _check_pre_grasp(res)
    sent = [q for arm, q in arm_moves if arm is res.arm]
    assert len(sent) == 1
    np.testing.assert_allclose(sent[0], res.plan.joints)
    np.testing.assert_allclose(res.joints_after, res.plan.joints)
    # the arm reports the planned TCP pose (its own kinematics differ from the published table by
    # the simulated calibration errors: millimetres)
    reached = res.arm.true_T_W_E()
    assert np.linalg.norm(reached[:3, 3] - res.plan.T_W_target[:3, 3]) < 0.01


def test_main_reports_json_and_exit_code(dry_loop, robot_loop_module, tiny_overrides, capsys):
    import json

    _, run = dry_loop
    assert robot_loop_module.main(["--out", str(run), "--skip-build", "--json", *tiny_overrides]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["executed"] is False and summary["part"] == "blossoms" and len(summary["joints_rad"]) == 6
    # a bad input is the project's error, reported as exit 2 by the program
    assert robot_loop_module.main(["--out", str(run / "missing"), "--skip-build", *tiny_overrides]) == 2
    assert "no such run folder" in capsys.readouterr().err
