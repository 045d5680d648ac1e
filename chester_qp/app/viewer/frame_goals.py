"""A live scenario for any robot: frame targets to drag, the rest of the body held.

:func:`frame_scenario` builds, for a :class:`~chester_qp.Robot` loaded from any file
(``cq.Robot("iiwa14.xml")``), what a scenario file would give: one point task per
named frame on level 0, in the world, holding where the frame is at the start; a
posture task on level 1 keeping every hinge and slide joint at its start value; the
joint limits. Free joints are locked (a floating base stays where it is: nothing
holds it up). The live viewer then lets the user drag each frame's goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...errors import InvalidInputError, check_name
from ...model.robot import Robot
from ...tasks import PointTask, PostureTask
from ..scenario import Scenario
from ..scenario.task_specs import PointSpec, PostureSpec, TaskSpec
from ..scenario.trajectories import Hold

__all__ = ["frame_scenario"]


def frame_scenario(
    robot: Robot,
    frames: Sequence[str],
    dt: float = 0.01,
    q_start: np.ndarray | None = None,
    gain: float = 20.0,
    posture_gain: float = 2.0,
    name: str = "frames",
) -> Scenario:
    """A scenario in which ``frames`` of ``robot`` follow goals a user places.

    Parameters
    ----------
    robot
        Any robot chester_qp loads.
    frames
        Bodies or sites whose origins get a point task (in the world).
    dt
        The control step (s).
    q_start
        The start configuration; default the model's first keyframe, else
        :meth:`~chester_qp.Robot.q_neutral`.
    gain, posture_gain
        The point tasks' and the posture's gains (1/s).
    name
        The scenario's name.

    Raises
    ------
    InvalidInputError
        No frames, or a robot without a hinge or slide joint to move.
    UnknownNameError
        A frame the robot does not have.
    """
    frames = list(frames)
    if not frames:
        raise InvalidInputError("frame_scenario needs at least one frame to steer")
    for frame in frames:
        check_name("frame", frame, robot.frame_names)
    if q_start is None:
        q_start = (
            robot.q_keyframe(robot.keyframe_names[0]) if robot.keyframe_names else robot.q_neutral()
        )
    q_start = robot.check_configuration(q_start, "q_start")
    moving = [j for j in robot.joint_names if robot.joint_type(j) in ("hinge", "slide")]
    if not moving:
        raise InvalidInputError("the robot has no hinge or slide joint for a controller to move")
    locked = [j for j in robot.joint_names if robot.joint_type(j) == "free"]
    specs: list[TaskSpec] = []
    for frame in frames:
        task = PointTask(frame, None, gain=gain, name=frame)
        spec = PointSpec(frame, 0, task, Hold(robot.frame_position(q_start, frame)))
        specs.append(spec)
    targets = {j: float(q_start[robot.joint_index(j)]) for j in moving}
    specs.append(PostureSpec("posture", 1, PostureTask(targets, gain=posture_gain)))
    scenario = Scenario(
        name=name,
        description=f"{', '.join(frames)} of {robot.path.name if robot.path else 'the robot'} "
        "following goals placed in the page",
        path=robot.path or Path("."),
        robot=robot,
        dt=float(dt),
        duration=10.0,
        q_start=q_start,
        controller_settings={"mode": "hqp", "solver": "daqp", "damping": [1e-4, 1e-6]},
        joint_limits=True,
        locked=locked,
        couplings=[],
        motions={},
        travel=None,
        task_specs=specs,
        render={"camera": {"body": robot.body_names[1] if len(robot.body_names) > 1 else "world",
                           "distance": 2.0}},
    )  # fmt: skip
    scenario.build_controller()  # refuses what cannot make a controller, here
    return scenario
