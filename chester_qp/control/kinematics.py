"""Forward kinematics of a step, on a controller's :class:`mink.Configuration`."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

__all__ = ["KinematicsUpdate"]


class KinematicsUpdate:
    """Runs the forward kinematics a step reads.

    What ``mink.Configuration.update`` does, without ``mj_comPos`` unless something
    reads MuJoCo's own Jacobians (mink's tasks and limits, frames on ball and free
    joints), and without ``mj_makeConstraint`` unless the model has equality
    constraints and something may read their rows (mink's tasks): the compiled frame
    kinematics read the joints' axes and anchors only, and chester_qp holds a model's
    couplings itself.

    Parameters
    ----------
    configuration
        The configuration to update.
    needs_com
        Whether ``mj_comPos`` must run too.
    needs_constraints
        Whether the equality constraints' rows must be made too.
    """

    def __init__(
        self, configuration: mink.Configuration, needs_com: bool, needs_constraints: bool = True
    ) -> None:
        self.configuration = configuration
        self.needs_com = needs_com
        self._plain = configuration.model.neq == 0 or not needs_constraints
        # The last data's qpos: MuJoCo's bindings make a new array object at every
        # attribute read, and an MjData's buffers never move.
        self._qpos: tuple[mujoco.MjData | None, np.ndarray] = (None, np.zeros(0))

    def __call__(self, q: np.ndarray) -> None:
        """Kinematics at ``q``."""
        if not self._plain:
            self.configuration.update(q)
            return
        model, data = self.configuration.model, self.configuration.data
        seen, qpos = self._qpos
        if seen is not data:
            qpos = data.qpos
            self._qpos = (data, qpos)
        qpos[:] = q
        mujoco.mj_kinematics(model, data)
        if self.needs_com:
            mujoco.mj_comPos(model, data)
