"""A robot program around GauTOAO's Python API: capture, build, answer a task, go to a pre-grasp pose.

    python examples/robot_loop.py                                   # the simulated world (default)
    python examples/robot_loop.py --config configs/ur3_d435i.yaml   # RealSense D435i + UR3 (the preset)
    python examples/robot_loop.py --execute                         # really move the arm (else dry run)

Steps, through ``gautoao_core``'s API only (no CLI):

1. ``run(config, out)``: capture the held object (the config's camera and arm plugins), preprocess,
   reconstruct (the query stage is left out: this program asks its own questions);
2. ``Scene.load(out)``, then ``scene.answer(object, task, T_W_E=...)`` with the arm's live pose, so
   the answer's ``T_W_O`` is where the part is now;
3. a pre-grasp pose: the TCP ``--standoff`` metres above the part's origin along the approach axis
   (the part axis nearest the base's +z, pointing up), in the tool's present orientation as far as
   the arm can keep it there (a UR3 holding the object at arm's length cannot always);
4. joint angles for it by damped least squares on the arm's published UR kinematics, fitted to the
   live state (so the model reproduces the arm's reported pose exactly): the position exactly, the
   orientation in what freedom is left; checked against the arm's joint limits; printed, and only
   with ``--execute`` sent to the arm.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gautoao_core import Answer, GautoaoError, Scene, run
from gautoao_core.config import resolve

#: arm plugin -> its kinematic base: the sim arm reports poses in the DH base frame, a UR
#: controller in the DH base frame turned half a turn about z.
BASES = {"sim": np.eye(4), "ur_rtde": np.diag([-1.0, -1.0, 1.0, 1.0])}


@dataclass
class Plan:
    """The pre-grasp target. approach: (3,) unit axis in W (up); T_W_target: (4, 4) TCP pose;
    joints: (6,) radians reaching it; residual_m: model position error at ``joints``."""

    approach: np.ndarray
    T_W_target: np.ndarray
    joints: np.ndarray
    residual_m: float


@dataclass
class LoopResult:
    answer: Answer
    plan: Plan
    T_W_E_before: np.ndarray
    joints_before: np.ndarray
    joints_after: np.ndarray
    executed: bool
    arm: Any


# ---------------------------------------------------------------------------- kinematics
def dh_fk(model: str, base: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(4, 4) flange pose for joints ``q`` from Universal Robots' published DH table."""
    from gautoao_plugins.ur_rtde.kinematics import ALPHA, DH

    d1, a2, a3, d4, d5, d6 = DH[model]
    d, a = (d1, 0.0, 0.0, d4, d5, d6), (0.0, a2, a3, 0.0, 0.0, 0.0)
    T = base.copy()
    for i, th in enumerate(q):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(ALPHA[i]), np.sin(ALPHA[i])
        T = T @ np.array([[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st],
                          [0.0, sa, ca, d[i]], [0.0, 0.0, 0.0, 1.0]])
    return T


def _rotvec(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def solve_ik(fk: Any, q0: np.ndarray, target: np.ndarray, *, iterations: int = 500, damping: float = 0.02,
             max_step: float = 0.1) -> tuple[np.ndarray, float]:
    """Joints near ``q0`` that put ``fk``'s position at ``target``'s and its orientation as near
    ``target``'s as that allows: damped least squares on the position, the orientation error
    reduced in the position task's null space (numerical Jacobians). Returns (joints, metres off)."""
    q = np.asarray(q0, np.float64).copy()

    def error(qq: np.ndarray) -> np.ndarray:
        T = fk(qq)
        return np.concatenate([target[:3, 3] - T[:3, 3], _rotvec(target[:3, :3] @ T[:3, :3].T)])

    for _ in range(iterations):
        e = error(q)
        if np.linalg.norm(e[:3]) < 1e-5 and np.linalg.norm(e[3:]) < 1e-4:
            break
        J = np.stack([(e - error(q + dq)) / 1e-6 for dq in np.eye(6) * 1e-6], axis=1)
        Jp, Jr = J[:3], J[3:]
        Jp_pinv = Jp.T @ np.linalg.inv(Jp @ Jp.T + damping**2 * np.eye(3))
        null = np.eye(6) - Jp_pinv @ Jp
        step = Jp_pinv @ e[:3] + null @ (Jr.T @ np.linalg.solve(Jr @ Jr.T + damping**2 * np.eye(3), e[3:]))
        q += step * min(1.0, max_step / max(float(np.abs(step).max()), 1e-12))
    return q, float(np.linalg.norm(error(q)[:3]))


def pre_grasp(answer: Answer, T_W_E: np.ndarray, standoff: float) -> tuple[np.ndarray, np.ndarray]:
    """(approach axis (3,), TCP target (4, 4)) above the part, in the orientation of ``T_W_E``
    (module docstring, step 3)."""
    if answer.T_W_O is None:
        raise GautoaoError("pre-grasp: the answer has no T_W_O; pass the arm's pose as T_W_E")
    R = answer.T_W_O[:3, :3]
    k = int(np.argmax(np.abs(R[2])))  # the part axis most aligned with the base's z
    a = R[:, k] * np.sign(R[2, k])
    T = np.array(T_W_E, np.float64)
    T[:3, 3] = answer.T_W_O[:3, 3] + standoff * a
    return a, T


# ---------------------------------------------------------------------------- the loop
def robot_loop(args: argparse.Namespace) -> LoopResult:
    config = args.config or Path(str(resources.files("gautoao_core") / "presets" / "demo.yaml"))
    out = Path(args.out)
    if not args.skip_build:
        run(config, out, overrides=[*args.override, "stages=[capture,preprocess,reconstruct]"])
    scene = Scene.load(out, overrides=args.override)
    cfg = resolve(scene.config, scene.registry, stages=["capture"])
    plugin = cfg.capture.arm.plugin
    if plugin not in BASES:
        raise GautoaoError(f"robot_loop: no kinematic model for arm plugin '{plugin}'; known: {sorted(BASES)}")
    model = str(getattr(cfg.capture.arm.options, "model", "ur3"))
    arm = cfg.capture.arm.create(scene.registry)
    with arm:
        state = arm.state()
        answer = scene.answer(args.object, args.task or scene.configured_tasks()[0][0], T_W_E=state.T_W_E)
        approach, target = pre_grasp(answer, state.T_W_E, args.standoff)
        # the published kinematics, with the flange-to-TCP transform taken from the live state
        tool = np.linalg.inv(dh_fk(model, BASES[plugin], state.joints)) @ state.T_W_E
        q, residual = solve_ik(lambda qq: dh_fk(model, BASES[plugin], qq) @ tool, state.joints, target)
        if residual > 1e-3:
            raise GautoaoError(f"robot_loop: no joint solution reaches the pre-grasp pose ({residual * 1000:.1f} mm "
                               "off); try a smaller --standoff or another start pose")
        arm.check_target(q)
        plan = Plan(approach=approach, T_W_target=target, joints=q, residual_m=residual)
        if args.execute:
            arm.move_joints(q, speed=args.speed, acceleration=args.acceleration)
        after = arm.state().joints
    return LoopResult(answer, plan, state.T_W_E, state.joints, after, bool(args.execute), arm)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, help="run config (default: the shipped sim demo preset; the robot: "
                                               "configs/ur3_d435i.yaml)")
    p.add_argument("--out", type=Path, default=Path("runs/robot-loop"), help="run folder (default runs/robot-loop)")
    p.add_argument("--object", help="object phrase (default: the capture's description)")
    p.add_argument("--task", help="task (default: the config's first task)")
    p.add_argument("--standoff", type=float, default=0.10, help="pre-grasp distance above the part, metres (0.10)")
    p.add_argument("--speed", type=float, default=0.3, help="joint speed for --execute, rad/s")
    p.add_argument("--acceleration", type=float, default=0.5, help="joint acceleration for --execute, rad/s^2")
    p.add_argument("--execute", action="store_true", help="move the arm (default: dry run, print the plan)")
    p.add_argument("--skip-build", action="store_true", help="reuse the scene already built in --out")
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.add_argument("-o", "--override", action="append", default=[], metavar="KEY=VALUE", help="config override")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # the library only logs (logger "gautoao"); a program shows what it wants of it
    logging.basicConfig(level=logging.WARNING if args.json else logging.INFO, format="%(name)s: %(message)s")
    try:
        res = robot_loop(args)
    except GautoaoError as exc:
        print(f"robot_loop: {exc}", file=sys.stderr)
        return 2
    a, plan = res.answer, res.plan
    summary = {"task": a.task, "part": a.part, "confidence": a.confidence, "T_W_O": a.T_W_O.tolist(),
               "approach_W": plan.approach.tolist(), "T_W_pre_grasp": plan.T_W_target.tolist(),
               "joints_rad": plan.joints.tolist(), "executed": res.executed}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        p = plan.T_W_target[:3, 3]
        print(f"task {a.task!r} -> part {a.part!r} (confidence {a.confidence:.2f})")
        print(f"pre-grasp TCP at [{p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}] m in the base frame, "
              f"joints [{', '.join(f'{np.degrees(v):+.1f}' for v in plan.joints)}] deg")
        print("moved the arm there" if res.executed else "dry run: the arm was not moved (pass --execute)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
