r"""The constraint interface: what a hard constraint contributes to a step's problem.

Hard constraints hold exactly (equalities) or never break (inequalities), at every
step and every priority level. A constraint type is one file: a :class:`Constraint`
subclass that overrides the hooks of what it contributes, each a statement about the
joint change :math:`\Delta q` of a step:

- :meth:`~Constraint.locked_dofs`: joints that keep their values, :math:`\Delta q_S = 0`;
- :meth:`~Constraint.prescribed_dofs` with :attr:`~Constraint.values`: joints that
  take given values, :math:`q_S + \Delta q_S = v`;
- :meth:`~Constraint.equalities`: linear relations :math:`C (q + \Delta q) = v`;
- :meth:`~Constraint.position_bounds`: :math:`l \le q + \Delta q \le h`;
- :meth:`~Constraint.speed_bounds`: :math:`|\Delta q| \le \dot q_{max} \Delta t`;
- :meth:`~Constraint.inequalities`: any rows :math:`G \Delta q \le h`, evaluated at
  every step (when :attr:`~Constraint.per_step` is true).

The controller's reduction (:class:`~chester_qp.control.reduction.Reduction`) collects
them through these hooks only: equalities leave the unknowns before anything is
solved, inequalities bound every level's QP.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import ClassVar

import mink
import numpy as np

from ..errors import ConstraintConflictError, InvalidInputError
from ..model.robot import Robot

__all__ = ["Constraint", "JointSet", "scalar_dof"]

_NO_DOFS = np.zeros(0, dtype=int)


def scalar_dof(robot: Robot, joint: str) -> int:
    """The dof of a hinge or slide joint; :class:`InvalidInputError` for a ball or free
    joint (from :meth:`Robot.joint_index`), :class:`UnknownNameError` for a name that
    does not exist."""
    robot.joint_index(joint)
    return int(robot.joint_dofs(joint)[0])


class Constraint:
    """Base of chester_qp's hard constraints; every hook contributes nothing unless a
    subclass overrides it.

    Attributes
    ----------
    name
        Name used in messages.
    unique
        Whether a controller takes at most one constraint of this type.
    per_step
        Whether :meth:`inequalities` gives rows at every step.
    """

    name: str = "Constraint"
    unique: ClassVar[bool] = False
    per_step: ClassVar[bool] = False

    @property
    def label(self) -> str:
        """How messages name this constraint."""
        return self.name

    def check(self, robot: Robot) -> None:
        """Check the constraint's joints against a robot (raises ``ChesterError``)."""

    def locked_dofs(self, robot: Robot) -> np.ndarray:
        r"""Joints held where they are: :math:`\Delta q_S = 0`."""
        return _NO_DOFS

    def prescribed_dofs(self, robot: Robot) -> np.ndarray:
        r"""Joints set to :attr:`values` at the end of every step."""
        return _NO_DOFS

    @property
    def values(self) -> np.ndarray | None:
        """The values of :meth:`prescribed_dofs` for the next step (``None`` if unset)."""
        return None

    def equalities(self, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
        r"""Rows ``(C (k, nq), v (k,))`` of :math:`C (q + \Delta q) = v`."""
        return np.zeros((0, robot.nv)), np.zeros(0)

    def position_bounds(self, robot: Robot) -> tuple[np.ndarray, np.ndarray] | None:
        r"""``(l, h)`` of :math:`l \le q + \Delta q \le h` (``±inf`` where unbounded)."""
        return None

    def speed_bounds(self, robot: Robot) -> np.ndarray | None:
        r""":math:`\dot q_{max}` of :math:`|\Delta q| \le \dot q_{max}\,\Delta t`."""
        return None

    def inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        r"""Rows ``(G (m, nv), h (m,))`` of :math:`G \Delta q \le h` at this step, or
        ``None`` when none are active."""
        return None


class JointSet(Constraint):
    """A constraint on a set of named joints.

    Parameters
    ----------
    joints
        Joint names.
    what
        The constraint's name, for messages.
    """

    def __init__(self, joints: Iterable[str], what: str) -> None:
        try:
            joints = [joints] if isinstance(joints, str) else list(joints)
        except TypeError:
            raise InvalidInputError(f"{what}: give joint names, got {joints!r}") from None
        if not joints or not all(isinstance(j, str) for j in joints):
            raise InvalidInputError(f"{what}: give at least one joint, by name; got {joints!r}")
        if len(set(joints)) != len(joints):
            raise ConstraintConflictError(f"{what}: a joint is named twice in {joints}")
        self.joints = joints
        self.name = what

    @property
    def label(self) -> str:
        """``Name([joints])``."""
        return f"{self.name}({self.joints})"

    def check(self, robot: Robot) -> None:
        """Check that every joint exists."""
        self.dofs(robot)

    def indices(self, robot: Robot) -> np.ndarray:
        """Indices in ``q`` of the joints (hinges and slides)."""
        return np.array([robot.joint_index(j) for j in self.joints], dtype=int)

    def dofs(self, robot: Robot) -> np.ndarray:
        """The dofs of the joints, in order (every dof of a ball or free joint)."""
        return np.concatenate([robot.joint_dofs(j) for j in self.joints]).astype(int)
