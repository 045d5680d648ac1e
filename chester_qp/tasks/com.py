r"""The centre-of-mass task: the robot's centre of mass in the world, on chosen axes.

.. math:: e = S\,(c(q) - c_d),\quad J = S\,\partial c/\partial q,\quad
          r = \Delta t\, S\,\big(v_d - \lambda\,(c(q) - c_d)\big)

where :math:`c = \sum_i m_i x_{c,i} / M` is the centre of mass of the bodies of the
tree of body 1 (the robot: what mink's ``ComTask`` controls, ``data.subtree_com[1]``)
and :math:`S` selects ``axes``. The centre of mass and its Jacobian come from
:class:`~chester_qp.model.frames.FrameRequests` (:meth:`~chester_qp.model.frames.
FrameRequests.add_com`, compiled on every joint type), as a frame would; its rows are
then a point task's, written by :func:`~chester_qp.tasks.point.point_rows`.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np

from ..errors import TaskDefinitionError
from ..model.frames import FrameRequests, robot_mass, subtree_bodies
from ..model.robot import Robot
from .base import Task
from .point import AxisRows, axes_of, axis_values, compiled_target

__all__ = ["ComTask"]


class ComTask(Task):
    r"""The robot's centre of mass in the world, on chosen axes.

    .. math:: e = S\,(c(q) - c_d),\quad J = S\,\partial c/\partial q,\quad
              r = \Delta t\, S\,\big(v_d - \lambda\,(c(q) - c_d)\big)

    with :math:`c` the centre of mass of the tree of body 1 (the whole robot when the
    world holds one tree, as for mink's ``ComTask``), :math:`c_d` its target and
    :math:`v_d` the target's velocity, both in the world, and :math:`S` selecting
    ``axes`` (``"xy"``: over the feet, at any height).

    Parameters
    ----------
    axes
        Which coordinates are controlled: a non-empty subset of ``"xyz"`` in order.
    gain
        Feedback gain :math:`\lambda` in 1/s.
    cost
        Weight of the task's rows inside its level, one number or one per axis.
    name
        Name used in records.
    """

    reports_condition = True

    def __init__(
        self,
        axes: str = "xyz",
        gain: float = 1.0,
        cost: float | Sequence[float] | np.ndarray = 1.0,
        name: str = "com",
    ) -> None:
        self.axis_indices = axes_of(axes, "ComTask: axes")
        self.axes = axes
        super().__init__(name, len(axes), gain, cost)
        self._target_position: np.ndarray | None = None
        self._target_velocity = np.zeros(len(axes))
        # Every new target is kept as the rows read it (live_parameters), as a point
        # task's: one tuple per task and step for the stack's kernel.
        self.keep_live_target(np.zeros(len(axes)), self._target_velocity)
        self._bodies: tuple[mujoco.MjModel, np.ndarray] | None = None

    # -- targets ---------------------------------------------------------------------

    def set_target(
        self,
        position: Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Set the goal :math:`c_d` and its velocity :math:`v_d` (feedforward), in the
        world: each on the task's axes or as a full ``(3,)`` vector; ``velocity=None``
        means a still target."""
        # Float vectors: one compiled pass (as PointTask.set_target); anything else, or
        # a bad value, takes the general path, which names the problem.
        fast = compiled_target(position, velocity, self.axis_indices)
        if fast is not None:
            self._target_position, self._target_velocity = fast
            self.keep_live_target(*fast)
            return
        p = axis_values(position, self.axis_indices, self.axes, f"{self.name}: target position")
        v = (
            np.zeros(self.dim)
            if velocity is None
            else axis_values(
                velocity, self.axis_indices, self.axes, f"{self.name}: target velocity"
            )
        )
        self._target_position, self._target_velocity = p, v
        self.keep_live_target(p, v)

    def set_target_from_configuration(self, configuration: mink.Configuration) -> None:
        """Set the target to the centre of mass at the configuration, still."""
        self.set_target(self.position(configuration))

    @property
    def target_position(self) -> np.ndarray | None:
        """The goal :math:`c_d` on the task's axes (``None`` until set)."""
        return self._target_position

    @property
    def target_velocity(self) -> np.ndarray:
        """The goal's velocity :math:`v_d` on the task's axes."""
        return self._target_velocity

    def missing_target(self) -> str | None:
        """Why the task cannot be evaluated yet, or ``None`` (a task that only bounds
        the centre of mass needs no target)."""
        if self._target_position is None and self.tracks:
            return "set_target() was never called"
        return None

    def value_offset(self) -> np.ndarray:
        """The target on the task's axes (zeros without one): the bounds are on the
        centre of mass itself."""
        return np.zeros(self.dim) if self._target_position is None else self._target_position

    # -- the model -------------------------------------------------------------------

    def check(self, robot: Robot) -> None:
        """Check that the robot has a mass to place."""
        self.check_model(robot.mj_model)

    def check_model(self, model: mujoco.MjModel) -> None:
        """Refuse a model whose robot has no mass (no centre of mass)."""
        if robot_mass(model) <= 0.0:
            raise TaskDefinitionError(
                f"{self.label}: the robot (the tree of body 1) has no mass, so no centre of mass"
            )

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """Every dof of the robot (the tree of body 1)."""
        model = robot.mj_model
        tree = set(subtree_bodies(model))
        return np.array([d for d in range(model.nv) if model.dof_bodyid[d] in tree], dtype=int)

    def position(self, configuration: mink.Configuration) -> np.ndarray:
        """The full ``(3,)`` centre of mass in the world at the configuration."""
        model, data = configuration.model, configuration.data
        if self._bodies is None or self._bodies[0] is not model:
            self._bodies = (model, np.array(subtree_bodies(model)))
        bodies = self._bodies[1]
        mass = model.body_mass[bodies]
        return mass @ data.xipos[bodies] / mass.sum()

    def point_request(self, model: mujoco.MjModel, frames: FrameRequests) -> int:
        """The robot's centre of mass in a stack's kinematics (one request, shared by
        every such task; :class:`~chester_qp.tasks.point.AxisRows`)."""
        self.check_model(model)
        return frames.add_com()

    def __repr__(self) -> str:
        return f"ComTask(axes={self.axes!r}, gain={self.gain}, name={self.name!r})"


ComTask.rows_type = AxisRows
