"""Compose a task stack by hand, in Python, and step a controller.

The front-right toe traces a small circle in the x-z plane of the body's level frame
(``world_yaw_d``). The controller may move the front-right leg's three joints and the
body's height (``base_vert``): four joints for a three-row toe task, so one
direction is left over. Three priority levels:

0. the toe's position (cq.PointTask, with the circle's velocity fed forward);
1. elbow down: the front-right foot joint toward -π/2 (cq.PostureTask). It can only
   use the direction level 0 leaves free: the body sinks while the leg bends, the toe
   staying on its circle;
2. a plain mink task, mink.DampingTask (smallest joint change), in whatever is left
   (nothing, here: the record's ``freedom`` says [4, 1, 0]).

Hard constraints: the joint limits, and a lock of every other joint.

    python examples/compose_tasks.py
"""

from __future__ import annotations

import mink
import numpy as np

import chester_qp as cq

DT = 0.01  # s
DURATION = 2.0  # s
RADIUS = 0.02  # m
OMEGA = 2 * np.pi  # rad/s: one turn a second
FREE = ["front_right_shoulder", "front_right_leg", "front_right_foot", "base_vert"]
TOE, FRAME = "front_right_toe_link", "world_yaw_d"


def circle(t: float, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and exact velocity on the circle; at t = 0 it is at ``centre + [0, 0, r]``."""
    s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
    position = centre + RADIUS * np.array([s, 0.0, c])
    velocity = RADIUS * OMEGA * np.array([c, 0.0, -s])
    return position, velocity


def main() -> None:
    robot = cq.Chester()

    # Start with the legs bent: with every leg straight (q = 0) the toe's Jacobian
    # has lost rank.
    start = {"world_vert": 0.4, "front_right_leg": 0.6, "front_right_foot": -1.2}
    q = robot.q_neutral()
    for joint, value in start.items():
        q[robot.joint_index(joint)] = value

    toe = cq.PointTask(TOE, relative_to=FRAME, axes="xyz", gain=20.0, name="toe")
    elbow = cq.PostureTask({"front_right_foot": -np.pi / 2}, gain=10.0, name="elbow_down")
    damping = mink.DampingTask(robot.mj_model, cost=1e-2)  # any mink.Task fits in a level
    others = [j for j in robot.joint_names if j not in FREE]
    controller = cq.Controller(
        robot,
        levels=[[toe], [elbow], [damping]],
        constraints=[cq.JointLimits(), cq.JointLock(others)],
        mode="hqp",
        solver="daqp",
    )
    print(controller.describe(), end="\n\n")

    # The circle passes through the toe's start position (its top point).
    centre = robot.frame_position(q, TOE, relative_to=FRAME) - np.array([0.0, 0.0, RADIUS])
    errors = []
    print(f"{'t (s)':>6} {'error mm':>9} {'level residuals':>26} {'freedom':>9} "
          f"{'cond':>6} {'solve µs':>9}  active limits")  # fmt: skip
    for k in range(1, round(DURATION / DT) + 1):
        t_prev, t = (k - 1) * DT, k * DT
        # As in the scenarios: the goal where the step starts, its velocity where it ends.
        toe.set_target(circle(t_prev, centre)[0], circle(t, centre)[1])
        q, info = controller.step(q, DT)
        goal, _ = circle(t, centre)
        error = robot.frame_position(q, TOE, relative_to=FRAME) - goal
        errors.append(np.linalg.norm(error))
        if k % 25 == 0:
            residuals = " ".join(f"{r:8.1e}" for r in info.level_residuals)
            print(
                f"{t:6.2f} {errors[-1] * 1e3:9.3f} {residuals:>26} {info.freedom!s:>9} "
                f"{info.condition['toe']:6.2f} {info.solve_time * 1e6:9.0f}  "
                f"{', '.join(info.active) or '-'}"
            )

    errors = np.array(errors) * 1e3
    settled = errors[round(0.5 / DT) :]
    foot, height = (q[robot.joint_index(j)] for j in ("front_right_foot", "base_vert"))
    print(
        f"\ntoe error: RMS {np.sqrt(np.mean(errors**2)):.3f} mm, largest after 0.5 s "
        f"{settled.max():.3f} mm; front_right_foot ends at {foot:.4f} rad (target "
        f"{-np.pi / 2:.4f}), the body {abs(height) * 1e3:.1f} mm lower"
    )
    print("\nthe last step's record (cq.StepInfo):")
    for field in ("mode", "solver", "level_residuals", "task_residuals", "out_of_reach",
                  "condition", "active", "freedom", "timings"):  # fmt: skip
        print(f"  {field:<16} {getattr(info, field)}")


if __name__ == "__main__":
    main()
