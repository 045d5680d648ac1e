r"""The posture task: named joints toward values.

.. math:: e = q_S - q_d,\quad J = S,\quad
          r = \Delta t\,\big(\dot q_d - \lambda\,(q_S - q_d)\big)

where :math:`S` selects the named joints. The report's elbow-down posture is every
foot joint toward :math:`-\pi/2`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from ..errors import TaskDefinitionError, UnknownNameError, as_number
from ..jit import kernel
from ..model.frames import FrameRequests
from ..model.robot import Robot
from .base import ModelNames, Task, TaskRows, finite_vector

__all__ = ["PostureRows", "PostureTask", "posture_rows"]


@kernel
def posture_rows(qpos, dofs, rows, cost, gain, target, velocity, dt, A, r, E):
    r"""The stack's rows of a posture task: row ``rows[i]`` selects joint
    :math:`s_i` with weight :math:`c_i`, :math:`e_i = q_{s_i} - q_{d,i}` and

    .. math:: r_i = c_i\,\Delta t\,\big(\dot q_{d,i} - \lambda\, e_i\big).
    """
    for i in range(dofs.size):
        row = rows[i]
        error = qpos[dofs[i]] - target[i]
        A[row, dofs[i]] = cost[i]
        E[row] = error
        r[row] = cost[i] * dt * (velocity[i] - gain * error)


class PostureTask(Task):
    r"""Drive named joints toward values.

    .. math:: e = q_S - q_d,\quad J = S,\quad
              r = \Delta t\,\big(\dot q_d - \lambda\,(q_S - q_d)\big)

    where :math:`S` selects the named joints.

    Parameters
    ----------
    targets
        ``{joint name: target value}``.
    gain
        Gain :math:`\lambda` in 1/s (the report's λs = 10).
    cost
        Weight of the rows inside the level, one number or one per joint.
    name
        Name used in records.
    """

    dls_role = "posture"
    selects_joints = True

    def __init__(
        self,
        targets: Mapping[str, float],
        gain: float = 1.0,
        cost: float | Sequence[float] | np.ndarray = 1.0,
        name: str = "posture",
    ) -> None:
        if not isinstance(targets, Mapping) or not targets:
            raise TaskDefinitionError(
                f"PostureTask {name!r}: targets must be a non-empty {{joint: value}} mapping"
            )
        self.joints = list(targets)
        super().__init__(name, len(self.joints), gain, cost)
        self.target = list(targets.values())
        self._target_velocity = np.zeros(len(self.joints))
        self.names = ModelNames()
        self._dofs: np.ndarray | None = None

    def set_target(
        self,
        values: Mapping[str, float] | Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """New target values, as ``{joint: value}`` for some joints or one per joint."""
        if isinstance(values, Mapping):
            unknown = [j for j in values if j not in self.joints]
            if unknown:
                raise UnknownNameError("joint of this posture", unknown[0], self.joints)
            target = self.target.copy()
            for joint, value in values.items():
                target[self.joints.index(joint)] = as_number(value, f"{self.name}: {joint}")
            self.target = target
        else:
            self.target = values
        self.target_velocity = np.zeros(self.dim) if velocity is None else velocity

    @property
    def target(self) -> np.ndarray:
        """The target values :math:`q_d`, one per joint."""
        return self._target

    @target.setter
    def target(self, values: Sequence[float] | np.ndarray) -> None:
        self._target = finite_vector(values, self.dim, f"{self.name}: targets")

    @property
    def target_velocity(self) -> np.ndarray:
        r"""The targets' velocities :math:`\dot q_d`, one per joint."""
        return self._target_velocity

    @target_velocity.setter
    def target_velocity(self, values: Sequence[float] | np.ndarray) -> None:
        self._target_velocity = finite_vector(values, self.dim, f"{self.name}: target velocity")

    def check(self, robot: Robot) -> None:
        """Check that every joint exists on the robot."""
        for joint in self.joints:
            robot.joint_index(joint)

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """The named joints."""
        return np.array([robot.joint_index(j) for j in self.joints], dtype=int)

    def dofs(self, model: mujoco.MjModel) -> np.ndarray:
        """Indices in ``q`` of the named joints."""
        if self._dofs is None or self.names.model is not model:
            self._dofs = np.array([self.names.resolve(model, "joint", j) for j in self.joints])
        return self._dofs

    def __repr__(self) -> str:
        return f"PostureTask({dict(zip(self.joints, self.target))}, gain={self.gain})"


class PostureRows(TaskRows[PostureTask]):
    """Every posture task of a stack: constant selection rows, wanted changes from
    the joint values."""

    def __init__(
        self,
        tasks: Sequence[PostureTask],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        self._layout = [
            (
                task,
                start + np.arange(task.dim, dtype=np.int64),
                task.dofs(model).astype(np.int64),
                np.ones(task.dim),
            )
            for task, start in zip(tasks, self.starts)
        ]

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The posture tasks' rows (see :class:`TaskRows`)."""
        qpos = configuration.data.qpos
        for task, rows, dofs, ones in self._layout:
            posture_rows(
                qpos,
                dofs,
                rows,
                task.cost if weighted else ones,
                task.gain,
                task.target,
                task.target_velocity,
                dt,
                A,
                r,
                E,
            )


PostureTask.rows_type = PostureRows
