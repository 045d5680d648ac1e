r"""Positions and Jacobians of many frame origins relative to reference frames, in one
pass over a MuJoCo ``MjData``.

For a frame :math:`f` and a reference :math:`r` (both bodies),

.. math::

    p = R_r^T (x_f - x_r),\qquad
    J = R_r^T \big(J_{p,f} - J_{p,r} + [x_f - x_r]_\times J_{\omega,r}\big),

the second being the derivative of the first (:math:`\dot R_r^T = -R_r^T[\omega_r]_\times`).
On hinge and slide joints this is, column by column, :math:`\pm R_r^T a_j \times (x_f -
c_j)` (or :math:`\pm R_r^T a_j`) from each joint's world axis and anchor, which one
compiled kernel evaluates for all frames (:func:`relative_frames`); models with ball or
free joints on a chain use MuJoCo's body Jacobians and :func:`relative_jacobian`
instead.

Tasks ask for the frames they need through :class:`FrameRequests`, so that a stack
evaluates the kinematics of all its tasks in one pass.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..jit import kernel

__all__ = [
    "FrameBatch",
    "FrameRequests",
    "joint_chain",
    "relative_frames",
    "relative_jacobian",
    "relative_position",
    "skew",
]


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


def relative_position(p_frame: np.ndarray, p_ref: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Position of a point in a reference frame: ``R_refᵀ (p − p_ref)``."""
    return R_ref.T @ (p_frame - p_ref)


def relative_jacobian(
    p_frame: np.ndarray,
    jac_frame: np.ndarray,
    p_ref: np.ndarray,
    R_ref: np.ndarray,
    jacp_ref: np.ndarray,
    jacr_ref: np.ndarray,
) -> np.ndarray:
    r"""Jacobian of :func:`relative_position` from world-frame Jacobians.

    .. math:: J = R_{ref}^T \left(J_p - J_{p,ref} + [p - p_{ref}]_\times J_{\omega,ref}\right)

    which is the derivative of :math:`R_{ref}^T (p - p_{ref})`, since
    :math:`\dot R_{ref}^T = -R_{ref}^T [\omega_{ref}]_\times`.
    """
    return R_ref.T @ (jac_frame - jacp_ref + skew(p_frame - p_ref) @ jacr_ref)


@kernel
def relative_frames(
    xpos, xmat, xanchor, xaxis, frames, references, pairs, signs, positions, jacobians
):
    r"""Positions and Jacobians of frame origins in their reference frames.

    For frame :math:`i` (body :math:`f`, reference body :math:`r`),
    :math:`p_i = R_r^T (x_f - x_r)` and the column of joint :math:`j` is

    .. math:: J_{i,j} = s_{ij}\, R_r^T \begin{cases} a_j \times (x_f - c_j) & \text{hinge}\\
              a_j & \text{slide}\end{cases}

    with :math:`a_j, c_j` the joint's world axis and anchor and :math:`s_{ij} = +1`
    for a joint on the frame's chain only, :math:`-1` on the reference's only (those
    on both move the two rigidly and are left out of ``pairs``).

    Parameters
    ----------
    xpos, xmat, xanchor, xaxis
        ``MjData`` arrays after ``mj_kinematics``.
    frames, references
        Body of every frame and of its reference, ``(n,)`` ints.
    pairs
        ``(P, 4)`` ints: frame index, dof column, joint id, 1 for a hinge (0 slide).
    signs
        ``(P,)`` :math:`s_{ij}`.
    positions, jacobians
        Outputs, ``(n, 3)`` and ``(n, 3, nv)``; columns not in ``pairs`` are left as
        they are (zero, once zeroed by the caller).
    """
    for i in range(frames.size):
        f, r = frames[i], references[i]
        for a in range(3):
            s = 0.0
            for b in range(3):
                s += xmat[r, 3 * b + a] * (xpos[f, b] - xpos[r, b])
            positions[i, a] = s
    w = np.empty(3)
    for k in range(pairs.shape[0]):
        i, dof, joint, hinge = pairs[k, 0], pairs[k, 1], pairs[k, 2], pairs[k, 3]
        f, r = frames[i], references[i]
        ax, ay, az = xaxis[joint, 0], xaxis[joint, 1], xaxis[joint, 2]
        if hinge:
            dx = xpos[f, 0] - xanchor[joint, 0]
            dy = xpos[f, 1] - xanchor[joint, 1]
            dz = xpos[f, 2] - xanchor[joint, 2]
            w[0], w[1], w[2] = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
        else:
            w[0], w[1], w[2] = ax, ay, az
        for a in range(3):
            jacobians[i, a, dof] = signs[k] * (
                xmat[r, a] * w[0] + xmat[r, 3 + a] * w[1] + xmat[r, 6 + a] * w[2]
            )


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
        self._jacp = np.zeros((3, nv))
        self._jacp_ref = np.zeros((3, nv))
        self._jacr_ref = np.zeros((3, nv))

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
        for i, (body, ref) in enumerate(zip(self.bodies, self.references)):
            mujoco.mj_jacBody(m, data, self._jacp, None, body)
            R_ref = data.xmat[ref].reshape(3, 3)
            self.positions[i] = relative_position(data.xpos[body], data.xpos[ref], R_ref)
            if ref == 0:
                self.jacobians[i] = self._jacp
                continue
            mujoco.mj_jacBody(m, data, self._jacp_ref, self._jacr_ref, ref)
            self.jacobians[i] = relative_jacobian(
                data.xpos[body], self._jacp, data.xpos[ref], R_ref, self._jacp_ref, self._jacr_ref
            )
        return self.positions, self.jacobians


class FrameRequests:
    """The frames the tasks of a stack need, evaluated together in one pass.

    Tasks call :meth:`add` while their stack is laid out; :meth:`build` then makes
    one :class:`FrameBatch` of them all, and :meth:`evaluate` fills
    :attr:`positions` and :attr:`jacobians` (row ``i`` for the ``i``-th request) at
    every step.

    Parameters
    ----------
    model
        The MuJoCo model.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._index: dict[tuple[int, int], int] = {}
        self.batch: FrameBatch | None = None
        self.positions = np.zeros((0, 3))
        self.jacobians = np.zeros((0, 3, model.nv))

    def add(self, body: int, reference: int) -> int:
        """Ask for the origin of ``body`` in ``reference`` (0: the world); its index."""
        if self.batch is not None:
            raise RuntimeError("FrameRequests.add after build()")
        return self._index.setdefault((int(body), int(reference)), len(self._index))

    def build(self) -> None:
        """Lay out the requested frames (once, after every task has asked)."""
        if self._index and self.batch is None:
            bodies, references = zip(*self._index)
            self.batch = FrameBatch(self.model, bodies, references)
            self.positions, self.jacobians = self.batch.positions, self.batch.jacobians

    @property
    def needs_com(self) -> bool:
        """Whether :meth:`evaluate` reads MuJoCo's Jacobians (which need ``mj_comPos``)."""
        return self.batch is not None and not self.batch.compiled

    def evaluate(self, data: mujoco.MjData) -> None:
        """Positions and Jacobians of every requested frame at ``data``'s kinematics."""
        if self.batch is not None:
            self.batch.evaluate(data)
