"""An arm's end effector traces a figure eight with its full pose.

Two priority levels:

0. the end effector's position and orientation (cq.FrameTask): a figure eight,
   20 cm wide and 10 cm high, in the plane across the arm, orientation held;
1. the start posture (cq.PostureTask), in the freedom left (a 7-joint arm has one).

    python examples/arm.py                     # example-robot-data's panda.urdf
    python examples/arm.py --model ../shared/robots/kuka_iiwa_14/scene.xml
    python examples/arm.py --mode weighted --out runs/arm
"""

from __future__ import annotations

import numpy as np

import chester_qp as cq

try:
    from . import _robots
except ImportError:  # run as a script
    import _robots

DEFAULT = "panda_description/urdf/panda.urdf"
WIDTH, HEIGHT, OMEGA = 0.1, 0.05, 2 * np.pi / 4.0  # m, m, rad/s: one eight in 4 s
HOME = {"joint2": -0.785, "joint4": -2.356, "joint6": 1.571, "joint7": 0.785}
EFFECTORS = ["attachment_site", "panda_hand_tcp", "panda_hand", "panda_link8", "tool0"]


def main() -> None:
    args = _robots.parser(__doc__, duration=4.0).parse_args()
    path = args.model or _robots.registry_model(DEFAULT)
    robot = _robots.load_robot(path, floating=False)
    q = _robots.start_configuration(robot, ["home"], HOME)
    effector = _robots.first_frame(robot, EFFECTORS)

    pose = cq.FrameTask(effector, gain=20.0, name="effector")
    posture = cq.PostureTask(_robots.hinge_targets(robot, q), gain=2.0, cost=1e-2)
    controller = cq.Controller(
        robot,
        levels=[[pose], [posture]],
        constraints=[cq.JointLimits()],
        mode=args.mode,
        solver=args.solver,
    )
    p0, r0 = robot.frame_pose(q, effector)

    def goal(t: float) -> tuple[np.ndarray, np.ndarray]:
        s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
        s2, c2 = np.sin(2 * OMEGA * t), np.cos(2 * OMEGA * t)
        p = p0 + np.array([0.0, WIDTH * s, HEIGHT * s2])
        return p, np.array([0.0, WIDTH * OMEGA * c, 2 * HEIGHT * OMEGA * c2])

    def set_targets(t_prev: float, t: float) -> None:
        pose.set_target(goal(t_prev)[0], r0, velocity=goal(t)[1])

    def position_error(q: np.ndarray, t: float) -> float:
        return float(np.linalg.norm(robot.frame_position(q, effector) - goal(t)[0]))

    def orientation_error(q: np.ndarray, t: float) -> float:
        r = robot.frame_pose(q, effector)[1]
        return float(np.arccos(np.clip((np.trace(r0.T @ r) - 1.0) / 2.0, -1.0, 1.0)))

    run = _robots.Run(
        robot,
        controller,
        {"position error (m)": position_error, "orientation error (rad)": orientation_error},
    )
    run.run(q, args.duration, args.dt, set_targets)
    summary = run.print_summary(
        f"arm ({path}, effector {effector}), {args.mode} + {args.solver}, {args.duration:g} s"
    )
    if args.out is not None:
        run.save(args.out, summary)


if __name__ == "__main__":
    main()
