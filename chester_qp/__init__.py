"""chester_qp: QP-based task-priority control of legged robots, built around Chester.

The public face::

    import chester_qp as cq

    robot = cq.Chester()
    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    elbow = cq.PostureTask({"front_right_foot": -1.5708}, gain=10.0)
    ctrl = cq.Controller(robot, levels=[[toe], [elbow]],
                         constraints=[cq.JointLimits(), cq.JointLock(["front_left_shoulder"])])
    toe.set_target(position, velocity)
    q_next, info = ctrl.step(q, dt)

    roll = cq.load_scenario("skate").run(duration=10.0, mode="hqp", solver="daqp")
"""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend when it is first imported: without a display, EGL
# (offscreen, on the CPU with Mesa) is the one that can render.
if (
    _sys.platform.startswith("linux")
    and not _os.environ.get("DISPLAY")
    and "MUJOCO_GL" not in _os.environ
):
    _os.environ["MUJOCO_GL"] = "egl"

from .app.rollout import Rollout
from .app.scenario import Scenario, list_scenarios, load_scenario
from .app.sweep import sweep, tune
from .constraints import (
    CollisionAvoidance,
    Constraint,
    Coupling,
    JointLimits,
    JointLock,
    Prescribed,
    VelocityLimits,
)
from .control.controller import MODES, Controller
from .control.records import StepInfo
from .errors import (
    ChesterError,
    ConcurrentUseError,
    ConstraintConflictError,
    InfeasibleStep,
    InvalidInputError,
    ScenarioError,
    SolverError,
    TaskDefinitionError,
    UnknownNameError,
)
from .model.robot import Chester, Robot
from .solvers import installed_solvers
from .tasks import JointCouplingTask, PointTask, PostureTask, Task
from .tasks.com import ComTask
from .tasks.damping import DampingTask
from .tasks.frame import FrameTask

__version__ = "0.1.0"

__all__ = [
    "MODES",
    "Chester",
    "ChesterError",
    "CollisionAvoidance",
    "ComTask",
    "ConcurrentUseError",
    "Constraint",
    "ConstraintConflictError",
    "Controller",
    "Coupling",
    "DampingTask",
    "FrameTask",
    "InfeasibleStep",
    "InvalidInputError",
    "JointCouplingTask",
    "JointLimits",
    "JointLock",
    "PointTask",
    "PostureTask",
    "Prescribed",
    "Robot",
    "Rollout",
    "Scenario",
    "ScenarioError",
    "SolverError",
    "StepInfo",
    "Task",
    "TaskDefinitionError",
    "UnknownNameError",
    "VelocityLimits",
    "installed_solvers",
    "list_scenarios",
    "load_scenario",
    "sweep",
    "tune",
]
