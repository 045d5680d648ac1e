"""Unitree G1: feet held, centre of mass over them, hands tracing circles.

Four priority levels on a floating base:

0. both feet held where they start, position and orientation (cq.FrameTask);
1. the centre of mass over the middle of the feet, on x and y (cq.ComTask);
2. each hand on a 5 cm circle in front of where it starts (cq.PointTask);
3. the start posture (cq.PostureTask).

    python examples/humanoid_g1.py                        # example-robot-data's g1 URDF
    python examples/humanoid_g1.py --model ../shared/robots/unitree_g1/scene.xml
    python examples/humanoid_g1.py --mode weighted --out runs/g1
"""

from __future__ import annotations

import mink
import numpy as np

import chester_qp as cq

try:
    from . import _robots
except ImportError:  # run as a script
    import _robots

DEFAULT = "g1_description/urdf/g1_29dof_rev_1_0.urdf"
RADIUS, OMEGA = 0.05, 2 * np.pi / 2.0  # m, rad/s
BENT = {"hip_pitch_joint": -0.3, "knee_joint": 0.6, "ankle_pitch_joint": -0.3, "elbow_joint": 0.8}


def main() -> None:
    args = _robots.parser(__doc__, level0=True, duration=4.0).parse_args()
    path = args.model or _robots.registry_model(DEFAULT)
    robot = _robots.load_robot(path, floating=True)
    q = _robots.start_configuration(robot, ["stand"], BENT, height=0.76)
    feet = [
        _robots.first_frame(robot, [f"{side}_foot", f"{side}_ankle_roll_link"])
        for side in ("left", "right")
    ]
    hands = [
        _robots.first_frame(
            robot, [f"{side}_palm", f"{side}_rubber_hand", f"{side}_wrist_yaw_link"]
        )
        for side in ("left", "right")
    ]

    foot_tasks = [cq.FrameTask(f, gain=100.0, name=f"foot_{f}") for f in feet]
    com = cq.ComTask(axes="xy", gain=5.0)
    hand_tasks = [cq.PointTask(h, gain=20.0, name=f"hand_{h}") for h in hands]
    posture = cq.PostureTask(_robots.hinge_targets(robot, q), gain=2.0, cost=1e-2)
    controller = cq.Controller(
        robot,
        levels=[foot_tasks, [com], hand_tasks, [posture]],
        constraints=[cq.JointLimits()],
        mode=args.mode,
        solver=args.solver,
        # The feet held to second order (--level0): by default one Gauss–Newton
        # correction of level 0 after every step takes off the step's curvature error
        # (µm, growing with the step); the feedforward takes it off in advance.
        **_robots.level0_options(args),
    )

    poses = {f: robot.frame_pose(q, f) for f in feet}
    for task, f in zip(foot_tasks, feet):
        task.set_target(*poses[f])
    middle = np.mean([poses[f][0] for f in feet], axis=0)
    com.set_target(middle[:2])
    hand0 = {h: robot.frame_position(q, h) for h in hands}

    def hand_goal(h: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
        p = hand0[h] + RADIUS * np.array([0.0, s, c - 1.0])
        return p, RADIUS * OMEGA * np.array([0.0, c, -s])

    def set_targets(t_prev: float, t: float) -> None:
        for task, h in zip(hand_tasks, hands):
            task.set_target(hand_goal(h, t_prev)[0], hand_goal(h, t)[1])

    def feet_drift(q: np.ndarray, t: float) -> float:
        return max(np.linalg.norm(robot.frame_position(q, f) - poses[f][0]) for f in feet)

    configuration = mink.Configuration(robot.mj_model)  # where ComTask reads the CoM

    def com_error(q: np.ndarray, t: float) -> float:
        configuration.update(q)
        return float(np.linalg.norm(com.position(configuration)[:2] - middle[:2]))

    def hand_error(q: np.ndarray, t: float) -> float:
        return max(np.linalg.norm(robot.frame_position(q, h) - hand_goal(h, t)[0]) for h in hands)

    run = _robots.Run(
        robot,
        controller,
        {"feet drift (m)": feet_drift, "CoM xy error (m)": com_error, "hand error (m)": hand_error},
    )
    run.run(q, args.duration, args.dt, set_targets)
    summary = run.print_summary(f"G1 ({path}), {args.mode} + {args.solver}, {args.duration:g} s")
    if args.out is not None:
        run.save(args.out, summary)


if __name__ == "__main__":
    main()
