"""Unitree Go1: four feet held, the trunk sways and rises past reach.

Three priority levels on a floating base (q: the free joint's position and
quaternion, then the twelve leg joints):

0. the four feet held where they start (cq.PointTask on each foot, world frame);
1. the trunk's pose (cq.FrameTask): it sways sideways and rises at 5 cm/s, until
   the legs are straight and the target is out of reach;
2. the legs' start posture (cq.PostureTask).

Under strict priority (hqp) the feet do not move while the trunk's target runs out
of reach: the trunk gets its least-squares best in what the feet leave free. The
weighted mode lets the feet slip instead.

    python examples/quadruped_go1.py                       # example-robot-data's go1.urdf
    python examples/quadruped_go1.py --model ../shared/robots/unitree_go1/scene.xml
    python examples/quadruped_go1.py --mode weighted --out runs/go1
"""

from __future__ import annotations

import numpy as np

import chester_qp as cq

try:
    from . import _robots
except ImportError:  # run as a script
    import _robots

DEFAULT = "go1_description/urdf/go1.urdf"
FEET = ("FR", "FL", "RR", "RL")
SWAY, OMEGA, RISE = 0.03, 2 * np.pi / 4.0, 0.05  # m, rad/s, m/s


def main() -> None:
    args = _robots.parser(__doc__, level0=True, duration=4.0).parse_args()
    path = args.model or _robots.registry_model(DEFAULT)
    robot = _robots.load_robot(path, floating=True)
    q = _robots.start_configuration(
        robot, ["home"], {"thigh_joint": 0.9, "calf_joint": -1.8}, height=0.27
    )
    feet = [_robots.first_frame(robot, [leg, f"{leg}_foot"]) for leg in FEET]
    trunk_frame = _robots.first_frame(robot, ["trunk", "base"])

    # Feet gain 1/dt: each step closes the whole drift left by the step before (the
    # second-order remainder of a linear step, ~1e-6 m at dt = 0.01 s).
    foot_tasks = [cq.PointTask(f, axes="xyz", gain=1.0 / args.dt, name=f"foot_{f}") for f in feet]
    trunk = cq.FrameTask(trunk_frame, gain=10.0, name="trunk")
    posture = cq.PostureTask(_robots.hinge_targets(robot, q), gain=2.0, cost=1e-2)
    controller = cq.Controller(
        robot,
        levels=[foot_tasks, [trunk], [posture]],
        constraints=[cq.JointLimits()],
        mode=args.mode,
        solver=args.solver,
        # The feet held to second order (--level0): by default one Gauss–Newton
        # correction of level 0 after every step takes off the step's curvature error
        # (µm, growing with the step); the feedforward takes it off in advance.
        **_robots.level0_options(args),
    )

    feet0 = {f: robot.frame_position(q, f) for f in feet}
    for task, f in zip(foot_tasks, feet):
        task.set_target(feet0[f])
    p0, r0 = robot.frame_pose(q, trunk_frame)

    def trunk_goal(t: float) -> tuple[np.ndarray, np.ndarray]:
        s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
        return p0 + [0.0, SWAY * s, RISE * t], np.array([0.0, SWAY * OMEGA * c, RISE])

    def set_targets(t_prev: float, t: float) -> None:
        trunk.set_target(trunk_goal(t_prev)[0], r0, velocity=trunk_goal(t)[1])

    def feet_drift(q: np.ndarray, t: float) -> float:
        return max(np.linalg.norm(robot.frame_position(q, f) - feet0[f]) for f in feet)

    def trunk_error(q: np.ndarray, t: float) -> float:
        return float(np.linalg.norm(robot.frame_position(q, trunk_frame) - trunk_goal(t)[0]))

    run = _robots.Run(
        robot, controller, {"feet drift (m)": feet_drift, "trunk error (m)": trunk_error}
    )
    q = run.run(q, args.duration, args.dt, set_targets)
    lost = [k for k, names in enumerate(run.reach_lost) if "trunk" in names]
    drift = run.errors["feet drift (m)"]
    rise = robot.frame_position(q, trunk_frame)[2] - p0[2]
    summary = run.print_summary(
        f"Go1 ({path}), {args.mode} + {args.solver}, {args.duration:g} s",
        {
            "trunk rise achieved (m)": float(rise),
            "trunk rise asked (m)": RISE * args.duration,
            "feet drift while the trunk is out of reach, max (m)": (
                max(drift[k] for k in lost) if lost else 0.0
            ),
        },
    )
    if args.out is not None:
        run.save(args.out, summary)


if __name__ == "__main__":
    main()
