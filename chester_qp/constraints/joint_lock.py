r"""Joints that keep their values exactly: :math:`\Delta q_S = 0`."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..model.robot import Robot
from .base import JointSet

__all__ = ["JointLock"]


class JointLock(JointSet):
    r"""Joints that keep their values exactly: :math:`\Delta q_S = 0`.

    Parameters
    ----------
    joints
        Joint names (the report locks ``front_left_shoulder`` and ``rear_left_shoulder``).
    """

    def __init__(self, joints: Iterable[str]) -> None:
        super().__init__(joints, "JointLock")

    def locked_dofs(self, robot: Robot) -> np.ndarray:
        """Every dof of the locked joints (a free joint's six, too)."""
        return self.dofs(robot)
