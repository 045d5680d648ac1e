r"""The tangent space a step lives in: :math:`\Delta q \in \mathbb{R}^{n_v}`, and where
each dof's value sits in :math:`q \in \mathbb{R}^{n_q}`.

A hinge or slide joint has one coordinate and one dof, and its limits, couplings and
prescriptions are statements about that coordinate. A ball joint (a unit quaternion,
three dofs) or a free joint (a position and a unit quaternion, six dofs) has no
scalar value per dof: steps on it are integrated on the manifold
(``mj_integratePos``), and a lock restores its coordinates exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..jit import kernel
from .native import address, call_integrate, function_address
from .robot import Robot

__all__ = ["Dofs"]


@kernel
def integrated(function, model, q, dq, out):
    """``out = q ⊕ Δq``: ``q`` copied into ``out``, then MuJoCo's ``mj_integratePos``
    (``function``, :func:`~chester_qp.model.native.function_address`, on the model's
    address) in place on it, as :meth:`Dofs.integrate` through the bindings."""
    for i in range(q.size):
        out[i] = q[i]
    call_integrate(function, model, out.ctypes.data, dq.ctypes.data, 1.0)


@kernel
def dof_values(q, qpos, out):
    """``out[d] = q[qpos[d]]`` where ``qpos[d] >= 0``, 0 elsewhere (ball and free
    joints' dofs): ``np.where(qpos >= 0, q[qpos], 0.0)`` in one pass."""
    for d in range(qpos.size):
        i = qpos[d]
        out[d] = q[i] if i >= 0 else 0.0


class Dofs:
    """A robot's dofs: their names, their coordinates in ``q`` and integration.

    Parameters
    ----------
    robot
        The robot.

    Attributes
    ----------
    qpos
        ``(nv,)``: the index in ``q`` of each hinge or slide dof, -1 on ball and free
        joints' dofs.
    scalar
        ``(nv,)``: whether a dof is a hinge or slide joint's.
    identity
        Whether ``q`` and ``Δq`` index the same coordinates (every joint a hinge or a
        slide): then ``q + Δq`` is the integration.
    names
        A name per dof: the joint's, with ``[k]`` for the k-th dof of a ball or free
        joint.
    native_integration
        ``(function, model)``: the addresses of MuJoCo's ``mj_integratePos`` and of the
        model's struct, for a kernel to integrate with
        (:func:`~chester_qp.model.native.call_integrate`); None where they cannot be
        had (the bindings integrate then).
    """

    def __init__(self, robot: Robot) -> None:
        model = robot.mj_model
        self.robot, self.model = robot, model
        self.nq, self.nv = robot.nq, robot.nv
        self.qpos = np.ascontiguousarray(robot.dof_qpos, dtype=np.int64)
        self.scalar = self.qpos >= 0
        self.identity = self.nq == self.nv and bool(np.all(self.qpos == np.arange(self.nv)))
        joint = model.dof_jntid
        names = robot.joint_names
        self.names = [
            names[j] if self.scalar[d] else f"{names[j]}[{d - model.jnt_dofadr[j]}]"
            for d, j in enumerate(joint)
        ]
        # MuJoCo's integration called from compiled code, (function, model) addresses
        # (model.native), or None: the bindings' call costs more than its own work.
        function = function_address("mj_integratePos")
        self.native_integration = (function, address(model)) if function else None

    def values(self, q: np.ndarray) -> np.ndarray:
        """The hinge and slide values of ``q``, one per dof (0 on ball and free dofs)."""
        if self.identity:
            return q
        out = np.empty(self.nv)
        dof_values(q, self.qpos, out)
        return out

    def coordinates(self, dofs: Sequence[int] | np.ndarray) -> np.ndarray:
        """Every coordinate of ``q`` of the joints these dofs belong to."""
        joints = sorted({int(self.model.dof_jntid[d]) for d in dofs})
        names = self.robot.joint_names
        if not joints:
            return np.zeros(0, dtype=int)
        return np.concatenate([self.robot.joint_qpos(names[j]) for j in joints]).astype(int)

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        r"""``q ⊕ Δq``: the robot's integration on the manifold (quaternions stay unit),
        as :meth:`Robot.integrate` without its checks: a step's ``q`` and ``Δq`` are
        float arrays of the right sizes already (a controller checked ``q``, and ``Δq``
        is its solution)."""
        if self.native_integration is not None and dq.flags.c_contiguous:
            out = np.empty(q.size)
            integrated(*self.native_integration, q, dq, out)
            return out
        out = q.copy()
        mujoco.mj_integratePos(self.model, out, dq, 1.0)
        return out
