"""Forward kinematics of a step, on a controller's :class:`mink.Configuration`."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from ..jit import kernel
from ..model.native import address, call_model_data, function_address

__all__ = ["KinematicsUpdate", "set_and_move"]


@kernel
def set_and_move(function, model, data, qpos, q):
    """``qpos[:] = q``, then ``function(model, data)``: MuJoCo's ``mj_kinematics`` by
    its :func:`~chester_qp.model.native.function_address`, on the structs' addresses,
    ``qpos`` the data's own view (the bindings' two calls, in one compiled one)."""
    for i in range(q.size):
        qpos[i] = q[i]
    call_model_data(function, model, data)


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
        # The last data's qpos and struct address: MuJoCo's bindings make a new array
        # object at every attribute read, and an MjData's buffers never move.
        self._qpos: tuple[mujoco.MjData | None, np.ndarray, int] = (None, np.zeros(0), 0)
        # mj_kinematics called from compiled code (model.native), where it can be had.
        self._native = function_address("mj_kinematics")
        self._model: tuple[mujoco.MjModel | None, int] = (None, 0)

    def __call__(self, q: np.ndarray) -> None:
        """Kinematics at ``q``."""
        if not self._plain:
            self.configuration.update(q)
            return
        model, data = self.configuration.model, self.configuration.data
        seen, qpos, at = self._qpos
        if seen is not data:
            qpos, at = data.qpos, address(data) if self._native else 0
            self._qpos = (data, qpos, at)
        if self._native and q.shape == qpos.shape:
            known, model_at = self._model
            if known is not model:
                model_at = address(model)
                self._model = (model, model_at)
            set_and_move(self._native, model_at, at, qpos, q)
        else:
            qpos[:] = q
            mujoco.mj_kinematics(model, data)
        if self.needs_com:
            mujoco.mj_comPos(model, data)
