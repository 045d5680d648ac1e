r"""Positions and Jacobians of many frame origins relative to reference frames, in one
pass over a MuJoCo ``MjData``.

For a frame :math:`f` and a reference :math:`r` (both bodies),

.. math::

    p = R_r^T (x_f - x_r),\qquad
    J = R_r^T \big(J_{p,f} - J_{p,r} + [x_f - x_r]_\times J_{\omega,r}\big),

the second being the derivative of the first (:math:`\dot R_r^T = -R_r^T[\omega_r]_\times`).
On hinge and slide joints this is, column by column, :math:`\pm R_r^T a_j \times (x_f -
c_j)` (or :math:`\pm R_r^T a_j`) from each joint's world axis and anchor, which one
compiled kernel evaluates for all frames (:func:`~chester_qp.kernels.relative_frames`);
models with ball or free joints on a chain use MuJoCo's body Jacobians instead, one
per frame and one per reference.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..kernels import relative_frames

__all__ = ["FrameBatch", "skew"]


def joint_chain(model: mujoco.MjModel, body: int) -> set[int]:
    """Dof indices of every joint between the world and ``body``."""
    dofs: set[int] = set()
    while body > 0:
        start, count = model.body_dofadr[body], model.body_dofnum[body]
        dofs.update(range(start, start + count))
        body = model.body_parentid[body]
    return dofs


def skew(v: np.ndarray) -> np.ndarray:
    r"""The cross-product matrix :math:`[v]_\times`, so that :math:`[v]_\times w = v \times w`."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class FrameBatch:
    """Relative positions and Jacobians of several bodies, evaluated together.

    Parameters
    ----------
    model
        The MuJoCo model.
    bodies
        Body id of every frame.
    references
        Body id of every frame's reference (0, the world, for none).
    """

    def __init__(self, model: mujoco.MjModel, bodies: Sequence[int], references: Sequence[int]):
        self.model = model
        self.bodies = np.asarray(bodies, dtype=np.int64)
        self.references = np.asarray(references, dtype=np.int64)
        n, nv = self.bodies.size, model.nv
        self.positions = np.zeros((n, 3))
        self.jacobians = np.zeros((n, 3, nv))
        # Every (frame, joint) pair that moves a frame relative to its reference, with
        # +1 for a joint on the frame's chain only and -1 on the reference's only;
        # joints on both chains move the two rigidly.
        pairs, signs = [], []
        for i, (body, ref) in enumerate(zip(self.bodies, self.references)):
            chain = joint_chain(model, body)
            above = joint_chain(model, ref) if ref else set()
            for dof in sorted(chain ^ above):
                joint = int(model.dof_jntid[dof])
                hinge = model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE
                pairs.append((i, dof, joint, int(hinge)))
                signs.append(1.0 if dof in chain else -1.0)
        self._pairs = np.array(pairs, dtype=np.int64).reshape(-1, 4)
        self._signs = np.array(signs)
        joints = self._pairs[:, 2]
        # Hinge and slide joints have one world axis each, which the compiled kernel
        # reads from MjData; ball and free joints go through mj_jacBody instead.
        self.compiled = bool(
            np.all(
                np.isin(
                    model.jnt_type[joints],
                    [mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE],
                )
            )
        )
        self.unique_refs, self._ref_index = np.unique(self.references, return_inverse=True)
        self._jacp = np.zeros((n, 3, nv))
        self._jacp_ref = np.zeros((self.unique_refs.size, 3, nv))
        self._jacr_ref = np.zeros((self.unique_refs.size, 3, nv))
        self._skew = np.zeros((n, 3, 3))

    def evaluate(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """``(positions (n, 3), jacobians (n, 3, nv))`` at ``data``'s kinematics.

        ``data`` must have run ``mj_kinematics``, and also ``mj_comPos`` unless
        :attr:`compiled` (both as :meth:`mink.Configuration.update` does). The returned
        arrays are reused by the next call.
        """
        if self.compiled:
            relative_frames(
                data.xpos,
                data.xmat,
                data.xanchor,
                data.xaxis,
                self.bodies,
                self.references,
                self._pairs,
                self._signs,
                self.positions,
                self.jacobians,
            )
            return self.positions, self.jacobians
        m = self.model
        for i, ref in enumerate(self.unique_refs):
            if ref:
                mujoco.mj_jacBody(m, data, self._jacp_ref[i], self._jacr_ref[i], ref)
        for i, body in enumerate(self.bodies):
            mujoco.mj_jacBody(m, data, self._jacp[i], None, body)
        ref = self._ref_index
        d = data.xpos[self.bodies] - data.xpos[self.references]
        R_t = data.xmat[self.references].reshape(-1, 3, 3).transpose(0, 2, 1)
        s = self._skew
        s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -d[:, 2], d[:, 1], -d[:, 0]
        s[:, 1, 0], s[:, 2, 0], s[:, 2, 1] = d[:, 2], -d[:, 1], d[:, 0]
        world = self._jacp - self._jacp_ref[ref] + s @ self._jacr_ref[ref]
        np.matmul(R_t, world, out=self.jacobians)
        np.matmul(R_t, d[:, :, None], out=self.positions[:, :, None])
        return self.positions, self.jacobians
