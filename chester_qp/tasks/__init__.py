"""Tasks: what the controller tries to achieve, one type per module.

Every task type is a :class:`Task` (its parameters, targets and checks) with a
:class:`TaskRows` (the compiled evaluation of its rows); any other :class:`mink.Task`
may stand in a level too (:mod:`.mink_task`).
"""

from .base import ModelNames, Task, TaskRows
from .com import ComTask
from .damping import DampingTask
from .frame import FrameTask
from .joint_coupling import JointCouplingTask
from .point import PointTask
from .posture import PostureTask
from .stacking import check_task, row_count, rows_type_of, task_name, task_rows

__all__ = [
    "ComTask",
    "DampingTask",
    "FrameTask",
    "JointCouplingTask",
    "ModelNames",
    "PointTask",
    "PostureTask",
    "Task",
    "TaskRows",
    "check_task",
    "row_count",
    "rows_type_of",
    "task_name",
    "task_rows",
]
