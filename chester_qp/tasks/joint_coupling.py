r"""The joint-coupling task: a linear combination of joints toward a value, softly.

.. math:: e = \sum_i c_i q_i - v,\quad J = c^T,\quad
          r = \Delta t\,\big(\dot v - \lambda\, e\big)

The soft counterpart of :class:`~chester_qp.Coupling`: where a coupling holds the
relation exactly at every level, this task asks for it at its own priority and
gives way to the levels above (for example, a board that should stay parallel to the
body unless a toe needs otherwise).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from ..errors import TaskDefinitionError, as_number, as_numbers
from ..jit import kernel
from ..model.frames import FrameRequests
from ..model.robot import Robot
from .base import ModelNames, Task, TaskRows

__all__ = ["JointCouplingRows", "JointCouplingTask", "joint_coupling_rows"]


@kernel
def joint_coupling_rows(qpos, dofs, coefficients, row, cost, gain, value, rate, dt, A, r, E):
    r"""The stack's row of a joint-coupling task: :math:`A_{row} = w\,c^T` on the
    joints ``dofs``, :math:`e = c^T q_S - v` and :math:`r = w\,\Delta t\,(\dot v -
    \lambda e)`."""
    error = -value
    for i in range(dofs.size):
        error += coefficients[i] * qpos[dofs[i]]
        A[row, dofs[i]] = cost * coefficients[i]
    E[row] = error
    r[row] = cost * dt * (rate - gain * error)


class JointCouplingTask(Task):
    r"""Drive :math:`\sum_i c_i q_i` toward a value, as a task of its level.

    .. math:: e = \sum_i c_i q_i - v,\quad J = c^T,\quad
              r = \Delta t\,\big(\dot v - \lambda\, e\big)

    Parameters
    ----------
    coefficients
        ``{joint: coefficient}``, at least one non-zero.
    value
        The target :math:`v`.
    gain
        Gain :math:`\lambda` in 1/s.
    cost
        Weight of the task's row inside its level.
    name
        Name used in records.
    """

    selects_joints = False
    linear = True

    def __init__(
        self,
        coefficients: Mapping[str, float],
        value: float = 0.0,
        gain: float = 1.0,
        cost: float = 1.0,
        name: str = "joint_coupling",
    ) -> None:
        if not isinstance(coefficients, Mapping) or not coefficients:
            raise TaskDefinitionError(
                f"JointCouplingTask {name!r}: give a non-empty {{joint: coefficient}} mapping"
            )
        values = as_numbers(
            list(coefficients.values()),
            len(coefficients),
            f"JointCouplingTask {name!r}: coefficients",
            TaskDefinitionError,
        )
        if not np.any(values != 0):
            raise TaskDefinitionError(
                f"JointCouplingTask {name!r}: one coefficient at least must be non-zero"
            )
        self.joints = list(coefficients)
        self.coefficients = values
        super().__init__(name, 1, gain, cost)
        self.names = ModelNames()
        self.set_target(value)

    def set_target(self, value: float, rate: float = 0.0) -> None:
        r"""The target :math:`v` and its rate of change :math:`\dot v` (feedforward)."""
        self.value = as_number(value, f"{self.label}: value")
        self._rate = np.array([as_number(rate, f"{self.label}: rate")])

    @property
    def target_velocity(self) -> np.ndarray:
        r"""The target's rate :math:`\dot v`, ``(1,)``."""
        return self._rate

    def check(self, robot: Robot) -> None:
        """Check that every joint exists on the robot."""
        self.moving_dofs(robot)

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """The coupled joints."""
        return np.array([robot.joint_index(j) for j in self.joints], dtype=int)

    def dofs(self, model: mujoco.MjModel) -> np.ndarray:
        """Indices in ``q`` of the coupled joints, on a MuJoCo model."""
        return np.array([self.names.resolve(model, "joint", j) for j in self.joints])

    def __repr__(self) -> str:
        terms = dict(zip(self.joints, self.coefficients.tolist()))
        return f"JointCouplingTask({terms}, value={self.value}, gain={self.gain})"


class JointCouplingRows(TaskRows[JointCouplingTask]):
    """Every joint-coupling task of a stack, one row each."""

    def __init__(
        self,
        tasks: Sequence[JointCouplingTask],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        self._layout = [
            (task, task.dofs(model).astype(np.int64), start)
            for task, start in zip(tasks, self.starts)
        ]

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The tasks' rows (see :class:`TaskRows`)."""
        qpos = configuration.data.qpos
        for task, dofs, row in self._layout:
            cost = float(task.cost[0]) if weighted else 1.0
            joint_coupling_rows(
                qpos,
                dofs,
                task.coefficients,
                row,
                cost,
                task.gain,
                task.value,
                float(task.target_velocity[0]),
                dt,
                A,
                r,
                E,
            )


JointCouplingTask.rows_type = JointCouplingRows
