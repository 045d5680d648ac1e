r"""Positions and Jacobians of many frame origins relative to reference frames, in one
pass over a MuJoCo ``MjData``.

For a frame :math:`f` and a reference :math:`r` (both bodies),

.. math::

    p = R_r^T (x_f - x_r),\qquad
    J = R_r^T \big(J_{p,f} - J_{p,r} + [x_f - x_r]_\times J_{\omega,r}\big),

the second being the derivative of the first (:math:`\dot R_r^T = -R_r^T[\omega_r]_\times`).
The reference's Jacobians are computed once per reference, not once per task, and the
algebra is batched over all frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

__all__ = ["FrameBatch", "skew"]


def joint_chain(model: mujoco.MjModel, body: int) -> set[int]:
    """Dof indices of every joint between the world and ``body``."""
    dofs: set[int] = set()
    while body > 0:
        start, count = model.body_dofadr[body], model.body_dofnum[body]
        dofs.update(range(start, start + count))
        body = model.body_parentid[body]
    return dofs


def _is_ancestor(model: mujoco.MjModel, ancestor: int, body: int) -> bool:
    """Whether ``ancestor`` is ``body`` or lies on its path to the world."""
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return ancestor == 0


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
        self.bodies = np.asarray(bodies, dtype=int)
        self.references = np.asarray(references, dtype=int)
        # When every reference is an ancestor of its frame (toes in world_yaw_d), the
        # joints above the reference move both rigidly and the others do not move the
        # reference: J = R_rᵀ J_{p,f} on the frame's own joints below the reference, 0
        # elsewhere. No reference Jacobian is needed.
        self._below = np.zeros((self.bodies.size, 1, model.nv))
        self.ancestors_only = True
        for i, (body, ref) in enumerate(zip(self.bodies, self.references)):
            chain = joint_chain(model, body)
            above = joint_chain(model, ref) if ref else set()
            if not (_is_ancestor(model, ref, body)):
                self.ancestors_only = False
            self._below[i, 0, sorted(chain - above)] = 1.0
        self._single_ref = (
            int(self.references[0]) if np.all(self.references == self.references[0]) else None
        )
        self.unique_refs, self._ref_index = np.unique(self.references, return_inverse=True)
        n, nv = self.bodies.size, model.nv
        self._jacp = np.zeros((n, 3, nv))
        self._jacp_ref = np.zeros((self.unique_refs.size, 3, nv))
        self._jacr_ref = np.zeros((self.unique_refs.size, 3, nv))
        self._skew = np.zeros((n, 3, 3))
        self.positions = np.zeros((n, 3))
        self.jacobians = np.zeros((n, 3, nv))

    def evaluate(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """``(positions (n, 3), jacobians (n, 3, nv))`` at ``data``'s kinematics.

        ``data`` must have run ``mj_kinematics`` and ``mj_comPos`` (as
        :meth:`mink.Configuration.update` does). The returned arrays are reused by the
        next call.
        """
        m = self.model
        if self.ancestors_only:
            for i, body in enumerate(self.bodies):
                mujoco.mj_jacBody(m, data, self._jacp[i], None, body)
            if self._single_ref is not None:
                ref = self._single_ref
                xpos = data.xpos
                R = data.xmat[ref].reshape(3, 3)
                d = xpos[self.bodies] - xpos[ref]
                np.matmul(d, R, out=self.positions)  # rows of Rᵀ d
                np.matmul(R.T, self._jacp * self._below, out=self.jacobians)
                return self.positions, self.jacobians
            d = data.xpos[self.bodies] - data.xpos[self.references]
            R_t = data.xmat[self.references].reshape(-1, 3, 3).transpose(0, 2, 1)
            np.matmul(R_t, self._jacp * self._below, out=self.jacobians)
            np.matmul(R_t, d[:, :, None], out=self.positions[:, :, None])
            return self.positions, self.jacobians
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
