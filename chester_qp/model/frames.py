r"""Poses and Jacobians of many frames relative to reference frames, and of the centre
of mass, in one pass over a MuJoCo ``MjData``.

A *frame* is fixed to a body: a body's own frame, a site (its body, with the site's
fixed position and rotation in it) or a point at an offset in a body
(:class:`FramePoint`). For a frame :math:`f` (origin :math:`x_f`, axes :math:`R_f` in
the world) and a reference :math:`r` (:math:`x_r`, :math:`R_r`),

.. math::

    p = R_r^T (x_f - x_r),\qquad R = R_r^T R_f,

    J = R_r^T \big(J_{p,f} - J_{p,r} + [x_f - x_r]_\times J_{\omega,r}\big),\qquad
    J_\omega = R_r^T \big(J_{\omega,f} - J_{\omega,r}\big),

the derivatives of :math:`p` (:math:`\dot R_r^T = -R_r^T[\omega_r]_\times`) and of
:math:`R` (:math:`\dot R = [J_\omega \dot q]_\times R`): :math:`J_\omega \dot q` is the
angular velocity of the frame relative to the reference, **expressed in the
reference frame**. Column by column, a dof with world axis :math:`a_j` and anchor
:math:`c_j` gives

.. math::

    J_{\cdot,j} = s_j R_r^T\, a_j \times (x_f - c_j),\quad
    J_{\omega,\cdot,j} = s_j R_r^T a_j \quad\text{(a rotation)};\qquad
    J_{\cdot,j} = s_j R_r^T a_j,\quad J_{\omega,\cdot,j} = 0 \quad\text{(a translation)}

with :math:`s_j = +1` for a dof on the frame's chain only and :math:`-1` on the
reference's only (a dof on both moves the two rigidly: its column is zero). MuJoCo's
joints are all of these:

- a hinge: one rotation about its world axis ``xaxis`` through ``xanchor``;
- a slide: one translation along ``xaxis``;
- a ball joint: three rotations about the axes of its body (the columns of the
  body's ``xmat``) through ``xanchor``, the angular velocity being expressed in the
  body's frame;
- a free joint: three translations along the world axes, then three rotations about
  its body's axes through the body's origin.

One compiled kernel (:func:`relative_frames`) evaluates every requested frame from
``xpos``, ``xmat``, ``xanchor`` and ``xaxis``, so that only ``mj_kinematics`` has to
run; the tests hold it to ``mujoco.mj_jac`` to 1e-12. The centre of mass of the robot,
:math:`c = \sum_i m_i x_{c,i} / M` over the bodies of the tree of body 1 (what
``data.subtree_com[1]`` holds and mink's ``ComTask`` controls), has the columns

.. math:: J_{c,\cdot,j} = \frac{1}{M}\, a_j \times (w_j - m_j c_j)\quad\text{or}\quad
          \frac{m_j}{M}\, a_j,

with :math:`m_j` and :math:`w_j` the mass and the mass-weighted sum of the centres
of mass of the bodies the dof moves (:func:`subtree_com`); it is a request like the
others (:meth:`FrameRequests.add_com`), with :math:`R = I` and :math:`J_\omega = 0`.

Tasks ask for the frames they need through :class:`FrameRequests`, so that a stack
evaluates the kinematics of all its tasks in one pass.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from ..errors import InvalidInputError, UnknownNameError
from ..jit import kernel

__all__ = [
    "FrameBatch",
    "FramePoint",
    "FrameRequests",
    "frame_names",
    "frame_table",
    "frames_and_com",
    "joint_chain",
    "moving_dofs",
    "relative_frames",
    "relative_jacobian",
    "relative_position",
    "resolve_frame",
    "robot_mass",
    "skew",
    "subtree_bodies",
    "subtree_com",
    "world_pose",
]

_ZERO = (0.0, 0.0, 0.0)
_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

# How a dof moves what is below it (the kernels' ``kind``).
SLIDE, HINGE, TRANSLATION, ROTATION = 0, 1, 2, 3
ROOT = 1  # the body whose tree is "the robot" for the centre of mass (as mink's ComTask)


class FramePoint(NamedTuple):
    """A frame fixed to a body.

    Attributes
    ----------
    body
        The body's id (0, the world, for a fixed frame).
    offset
        The frame's origin in the body's frame.
    rotation
        The frame's axes in the body's frame: a 3×3 rotation, row by row (9 numbers).
    """

    body: int
    offset: tuple[float, float, float] = _ZERO
    rotation: tuple[float, ...] = _IDENTITY

    @classmethod
    def of(
        cls, body: int, offset: ArrayLike | None = None, rotation: ArrayLike | None = None
    ) -> FramePoint:
        """A frame of ``body``, at ``offset`` with axes ``rotation`` (3×3) in it."""
        o = _ZERO if offset is None else _numbers(offset, (3,), "offset")
        R = _IDENTITY if rotation is None else _numbers(rotation, (3, 3), "rotation")
        return cls(int(body), o, R)  # type: ignore[arg-type]

    @property
    def has_offset(self) -> bool:
        """Whether the origin is not the body's."""
        return self.offset != _ZERO

    @property
    def has_rotation(self) -> bool:
        """Whether the axes are not the body's."""
        return self.rotation != _IDENTITY


def _numbers(value: ArrayLike, shape: tuple[int, ...], what: str) -> tuple[float, ...]:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = np.zeros(0)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise InvalidInputError(
            f"a frame's {what} must be {'x'.join(map(str, shape))} finite numbers, got {value!r}"
        )
    return tuple(float(x) for x in array.reshape(-1))


def _unique(names: Sequence[str], kind: str, taken: Sequence[str] = ()) -> list[str]:
    """Every element's name: its own, or ``{kind}{i}`` for an unnamed one (``i`` its
    id), with ``_1``, ``_2``, ... appended where that name is taken (``taken``, or
    given to another element)."""
    used = {*names, *taken}
    out = []
    for i, name in enumerate(names):
        if not name or name in taken:
            base, n = name or f"{kind}{i}", 1
            name = base
            while name in used:
                name, n = f"{base}_{n}", n + 1
            used.add(name)
        out.append(name)
    return out


def frame_table(model: mujoco.MjModel) -> dict[str, FramePoint]:
    """Every frame of ``model`` by name, as :class:`~chester_qp.Robot` names them: the
    bodies (an unnamed one is ``body{i}``), then the sites (an unnamed one is
    ``site{i}``, one named like a body gets ``_1``), each with its body and, for a
    site, its position and rotation in that body."""
    bodies = _unique([model.body(i).name for i in range(model.nbody)], "body")
    sites = _unique([model.site(i).name for i in range(model.nsite)], "site", bodies)
    table = {name: FramePoint(b) for b, name in enumerate(bodies)}
    for s, name in enumerate(sites):
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, model.site_quat[s])
        table[name] = FramePoint.of(model.site_bodyid[s], model.site_pos[s], rotation.reshape(3, 3))
    return table


def frame_names(model: mujoco.MjModel) -> list[str]:
    """Every name a frame may have on ``model``: its bodies' and its sites'
    (:func:`frame_table`)."""
    return list(frame_table(model))


def resolve_frame(model: mujoco.MjModel, name: str, offset: ArrayLike | None = None) -> FramePoint:
    """The frame a name gives on ``model``: a body's, or else a site's (its body with
    the site's position and rotation in it), named as in :func:`frame_table`; with
    ``offset``, the point at ``offset`` in that frame's axes (the frame's rotation is
    kept).

    Raises :class:`~chester_qp.errors.UnknownNameError` naming the bodies and sites.
    """
    if not isinstance(name, str):
        raise UnknownNameError("frame", name, frame_names(model))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    site = -1 if body >= 0 else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    if body >= 0:
        frame = FramePoint(int(body))
    elif site >= 0:
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, model.site_quat[site])
        frame = FramePoint.of(model.site_bodyid[site], model.site_pos[site], rotation.reshape(3, 3))
    else:
        # Not a MuJoCo name: one given to an unnamed or a shadowed element, or none.
        table = frame_table(model)
        if name not in table:
            raise UnknownNameError("frame", name, table)
        frame = table[name]
    if offset is None:
        return frame
    shift = np.asarray(_numbers(offset, (3,), "offset"))
    R = np.reshape(frame.rotation, (3, 3))
    return FramePoint.of(frame.body, np.asarray(frame.offset) + R @ shift, R)


def world_pose(data: mujoco.MjData, frame: FramePoint) -> tuple[np.ndarray, np.ndarray]:
    """Origin ``(3,)`` and axes ``(3, 3)`` of ``frame`` in the world, at ``data``'s
    kinematics."""
    R_body = data.xmat[frame.body].reshape(3, 3)
    x = data.xpos[frame.body] + R_body @ np.asarray(frame.offset)
    return x, R_body @ np.reshape(frame.rotation, (3, 3))


def joint_chain(model: mujoco.MjModel, body: int) -> set[int]:
    """Dof indices of every joint between the world and ``body`` (a new set)."""
    chains = _CHAINS.get(model)
    if chains is None:
        chains = _CHAINS[model] = [frozenset(_walk_chain(model, b)) for b in range(model.nbody)]
    return set(chains[body])


# Every body's chain, per model: a compiled model's tree does not change, and a
# controller's build asks for the chains of the same few bodies a few dozen times.
_CHAINS: weakref.WeakKeyDictionary[mujoco.MjModel, list[frozenset[int]]] = (
    weakref.WeakKeyDictionary()
)


def _walk_chain(model: mujoco.MjModel, body: int) -> set[int]:
    """:func:`joint_chain` walked up the tree from ``body``."""
    dofs: set[int] = set()
    while body > 0:
        start, count = int(model.body_dofadr[body]), int(model.body_dofnum[body])
        dofs.update(range(start, start + count))
        body = int(model.body_parentid[body])
    return dofs


def moving_dofs(model: mujoco.MjModel, body: int, reference: int = 0) -> list[int]:
    """Dofs that move ``body`` relative to ``reference``, in order: those on one of the
    two chains and not on both (a dof on both moves them rigidly)."""
    return sorted(joint_chain(model, body) ^ joint_chain(model, reference))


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


def _dof_motions(model: mujoco.MjModel, dof: int) -> tuple[int, int, int, int]:
    """``(joint, kind, k, body)`` of a dof: how it moves what is below it."""
    joint = int(model.dof_jntid[dof])
    k = dof - int(model.jnt_dofadr[joint])
    kind = {
        int(mujoco.mjtJoint.mjJNT_SLIDE): SLIDE,
        int(mujoco.mjtJoint.mjJNT_HINGE): HINGE,
        int(mujoco.mjtJoint.mjJNT_BALL): ROTATION,
        int(mujoco.mjtJoint.mjJNT_FREE): TRANSLATION if k < 3 else ROTATION,
    }[int(model.jnt_type[joint])]
    return joint, kind, k % 3, int(model.jnt_bodyid[joint])


@kernel
def relative_frames(xpos, xmat, xanchor, xaxis, layout, placements, pairs, pose, jacobian):
    r"""Poses and Jacobians of frames in their reference frames.

    For frame :math:`i` (body :math:`f`, reference body :math:`r`), with
    :math:`x_f = x_{f}^{body} + R_f^{body} o_f` and :math:`R_f = R_f^{body} Q_f` (and
    the same for the reference):

    .. math:: p_i = R_r^T (x_f - x_r),\quad R_i = R_r^T R_f,

    and the columns of every dof :math:`j` that moves one and not the other,

    .. math:: J_{i,j} = s_{ij}\, R_r^T \begin{cases} a_j \times (x_f - c_j) &
              \text{rotation}\\ a_j & \text{translation}\end{cases},\qquad
              J_{\omega,i,j} = s_{ij}\, R_r^T \begin{cases} a_j & \text{rotation}\\
              0 & \text{translation}\end{cases}

    with :math:`c_j` the joint's world anchor and :math:`a_j` its world axis
    (``xaxis`` of a hinge or a slide, world axis :math:`k` for a free joint's
    translation :math:`k`, column :math:`k` of the joint body's ``xmat`` for a ball or
    free joint's rotation :math:`k`), :math:`s_{ij} = +1` on the frame's chain only,
    :math:`-1` on the reference's only.

    Parameters
    ----------
    xpos, xmat, xanchor, xaxis
        ``MjData`` arrays after ``mj_kinematics``.
    layout
        ``(n, 4)`` ints: the frame's body, the reference's body, and the flags of the
        frame and of the reference: bit 0 if its offset is not zero, bit 1 if its
        rotation is not the identity (otherwise they are not read: a body's own frame
        is ``xpos`` and ``xmat`` exactly); bit 2 of the frame's: not a frame (the row
        is skipped); bit 3 of the frame's: its position only (its rotation and angular
        Jacobian are not computed, and stay as they are).
    placements
        ``(n, 2, 4, 3)``: for the frame (0) and its reference (1), the offset
        :math:`o` (row 0) and the rotation :math:`Q` (rows 1–3) in the body's frame.
    pairs
        ``(P, 7)`` ints, in the order of the frames: frame index, dof column, joint
        id, kind (0 slide, 1 hinge, 2 translation along world axis ``k``, 3 rotation
        about the joint body's axis ``k``), ``k``, the joint's body, and :math:`s_{ij}`.
    pose, jacobian
        Outputs, ``(n, 3, 4)`` (:math:`[R_i \mid p_i]`) and ``(n, 6, nv)``
        (:math:`J_i` above :math:`J_{\omega,i}`); columns not in ``pairs`` are left as
        they are (zero, once zeroed by the caller).
    """
    # Everything is kept in scalars (no array is allocated): the frame's origin
    # x0, x1, x2 and the reference's axes r00 … r22 (R_r, row by row), then each of
    # the frame's pairs, which come in the order of the frames.
    k = 0
    for i in range(layout.shape[0]):
        f, r, f_flags, r_flags = layout[i, 0], layout[i, 1], layout[i, 2], layout[i, 3]
        if f_flags & 4:
            continue
        # Indices, not slices, are passed on: a slice is a new array to count
        # references of, and that costs more than the arithmetic here.
        x0, x1, x2 = _placed_origin(xpos, xmat, f, f_flags, placements, i, 0)
        y0, y1, y2 = _placed_origin(xpos, xmat, r, r_flags, placements, i, 1)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _placed_axes(xmat, r, r_flags, placements, i)
        d0, d1, d2 = x0 - y0, x1 - y1, x2 - y2
        pose[i, 0, 3] = 0.0 + r00 * d0 + r10 * d1 + r20 * d2
        pose[i, 1, 3] = 0.0 + r01 * d0 + r11 * d1 + r21 * d2
        pose[i, 2, 3] = 0.0 + r02 * d0 + r12 * d1 + r22 * d2
        # R = R_rᵀ R_f, column by column of R_f.
        oriented = not f_flags & 8
        for b in range(3 if oriented else 0):
            f0, f1, f2 = xmat[f, b], xmat[f, 3 + b], xmat[f, 6 + b]
            if f_flags & 2:
                q0, q1, q2 = placements[i, 0, 1, b], placements[i, 0, 2, b], placements[i, 0, 3, b]
                f0 = xmat[f, 0] * q0 + xmat[f, 1] * q1 + xmat[f, 2] * q2
                f1 = xmat[f, 3] * q0 + xmat[f, 4] * q1 + xmat[f, 5] * q2
                f2 = xmat[f, 6] * q0 + xmat[f, 7] * q1 + xmat[f, 8] * q2
            pose[i, 0, b] = r00 * f0 + r10 * f1 + r20 * f2
            pose[i, 1, b] = r01 * f0 + r11 * f1 + r21 * f2
            pose[i, 2, b] = r02 * f0 + r12 * f1 + r22 * f2
        while k < pairs.shape[0] and pairs[k, 0] == i:
            _dof_columns(
                xmat, xanchor, xaxis, pairs, k, i, x0, x1, x2,
                r00, r01, r02, r10, r11, r12, r20, r21, r22, oriented, jacobian,
            )  # fmt: skip
            k += 1


@kernel
def _placed_origin(xpos, xmat, body, flags, placements, i, side):
    """World origin :math:`x_b + R_b o` of a frame fixed in ``body`` (``o``, row 0 of
    ``placements[i, side]``, read only if bit 0 of ``flags`` is set)."""
    x0, x1, x2 = xpos[body, 0], xpos[body, 1], xpos[body, 2]
    if flags & 1:
        o0, o1, o2 = placements[i, side, 0, 0], placements[i, side, 0, 1], placements[i, side, 0, 2]
        x0 += xmat[body, 0] * o0 + xmat[body, 1] * o1 + xmat[body, 2] * o2
        x1 += xmat[body, 3] * o0 + xmat[body, 4] * o1 + xmat[body, 5] * o2
        x2 += xmat[body, 6] * o0 + xmat[body, 7] * o1 + xmat[body, 8] * o2
    return x0, x1, x2


@kernel
def _placed_axes(xmat, body, flags, placements, i):
    """World rotation :math:`R_b Q` of the reference frame ``i``, fixed in ``body``, row
    by row (``Q``, rows 1–3 of ``placements[i, 1]``, read only if bit 1 of ``flags`` is
    set)."""
    r00, r01, r02 = xmat[body, 0], xmat[body, 1], xmat[body, 2]
    r10, r11, r12 = xmat[body, 3], xmat[body, 4], xmat[body, 5]
    r20, r21, r22 = xmat[body, 6], xmat[body, 7], xmat[body, 8]
    if flags & 2:
        q = placements[i, 1]  # rows 1-3: Q (a slice, rare: a rotated reference)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * q[1, 0] + r01 * q[2, 0] + r02 * q[3, 0],
            r00 * q[1, 1] + r01 * q[2, 1] + r02 * q[3, 1],
            r00 * q[1, 2] + r01 * q[2, 2] + r02 * q[3, 2],
            r10 * q[1, 0] + r11 * q[2, 0] + r12 * q[3, 0],
            r10 * q[1, 1] + r11 * q[2, 1] + r12 * q[3, 1],
            r10 * q[1, 2] + r11 * q[2, 2] + r12 * q[3, 2],
            r20 * q[1, 0] + r21 * q[2, 0] + r22 * q[3, 0],
            r20 * q[1, 1] + r21 * q[2, 1] + r22 * q[3, 1],
            r20 * q[1, 2] + r21 * q[2, 2] + r22 * q[3, 2],
        )
    return r00, r01, r02, r10, r11, r12, r20, r21, r22


@kernel
def _dof_columns(
    xmat, xanchor, xaxis, pairs, k, i, x0, x1, x2,
    r00, r01, r02, r10, r11, r12, r20, r21, r22, oriented, jacobian,
):  # fmt: skip
    """The columns of (frame, dof) pair ``k`` of :func:`relative_frames` (see there),
    with the frame's origin ``x`` and the reference's axes ``r`` (row by row); the
    angular rows only if ``oriented``."""
    dof, joint, kind, axis, body = pairs[k, 1], pairs[k, 2], pairs[k, 3], pairs[k, 4], pairs[k, 5]
    sign = float(pairs[k, 6])
    if kind == 0 or kind == 1:
        ax, ay, az = xaxis[joint, 0], xaxis[joint, 1], xaxis[joint, 2]
    elif kind == 2:
        ax = 1.0 if axis == 0 else 0.0
        ay = 1.0 if axis == 1 else 0.0
        az = 1.0 if axis == 2 else 0.0
    else:
        ax, ay, az = xmat[body, axis], xmat[body, 3 + axis], xmat[body, 6 + axis]
    if kind == 1 or kind == 3:
        dx = x0 - xanchor[joint, 0]
        dy = x1 - xanchor[joint, 1]
        dz = x2 - xanchor[joint, 2]
        w0, w1, w2 = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
    else:
        w0, w1, w2 = ax, ay, az
    if oriented and (kind == 1 or kind == 3):
        jacobian[i, 3, dof] = sign * (r00 * ax + r10 * ay + r20 * az)
        jacobian[i, 4, dof] = sign * (r01 * ax + r11 * ay + r21 * az)
        jacobian[i, 5, dof] = sign * (r02 * ax + r12 * ay + r22 * az)
    jacobian[i, 0, dof] = sign * (r00 * w0 + r10 * w1 + r20 * w2)
    jacobian[i, 1, dof] = sign * (r01 * w0 + r11 * w1 + r21 * w2)
    jacobian[i, 2, dof] = sign * (r02 * w0 + r12 * w1 + r22 * w2)


@kernel
def subtree_com(xipos, xmat, xanchor, xaxis, body_mass, parents, members, dofs, com, jac):
    r"""The centre of mass of a tree of bodies and its Jacobian.

    .. math:: c = \frac{1}{M}\sum_{i} m_i x_{c,i},\qquad
              J_{\cdot,j} = \frac{1}{M}\begin{cases} a_j \times (w_j - m_j c_j) &
              \text{rotation}\\ m_j a_j & \text{translation}\end{cases}

    over the bodies :math:`i` of the tree (``xipos``: their centres of mass), with
    :math:`M` its mass, and for each dof :math:`j`, :math:`m_j` and :math:`w_j` the
    mass and :math:`\sum m_i x_{c,i}` of the bodies below the dof's joint (its body's
    subtree), :math:`a_j, c_j` as in :func:`relative_frames`. NumPy, for the tree of
    body ``b``: ``data.subtree_com[b]`` and ``mujoco.mj_jacSubtreeCom(model, data,
    jac, b)``.

    Parameters
    ----------
    xipos, xmat, xanchor, xaxis
        ``MjData`` arrays after ``mj_kinematics``.
    body_mass, parents
        ``model.body_mass`` and ``model.body_parentid``.
    members
        The bodies of the tree, children before parents and its root last (MuJoCo
        numbers a body after its parent, so descending ids will do).
    dofs
        ``(D, 5)`` ints: dof column, joint id, kind, ``k`` and the joint's body (as
        ``pairs`` of :func:`relative_frames`), for every dof of the tree.
    com, jac
        Outputs ``(3,)`` and ``(3, nv)``; columns not in ``dofs`` are left as they are.
    """
    masses = np.zeros(body_mass.size)
    sums = np.zeros((body_mass.size, 3))
    root = members[members.size - 1]
    for n in range(members.size):
        b = members[n]
        masses[b] = body_mass[b]
        for a in range(3):
            sums[b, a] = body_mass[b] * xipos[b, a]
    for n in range(members.size - 1):
        b = members[n]
        p = parents[b]
        masses[p] += masses[b]
        for a in range(3):
            sums[p, a] += sums[b, a]
    total = masses[root]
    for a in range(3):
        com[a] = sums[root, a] / total
    for n in range(dofs.shape[0]):
        dof, joint, kind, axis, body = dofs[n, 0], dofs[n, 1], dofs[n, 2], dofs[n, 3], dofs[n, 4]
        m = masses[body]
        if kind == 0 or kind == 1:
            ax, ay, az = xaxis[joint, 0], xaxis[joint, 1], xaxis[joint, 2]
        elif kind == 2:
            ax, ay, az = 0.0, 0.0, 0.0
            if axis == 0:
                ax = 1.0
            elif axis == 1:
                ay = 1.0
            else:
                az = 1.0
        else:
            ax, ay, az = xmat[body, axis], xmat[body, 3 + axis], xmat[body, 6 + axis]
        if kind == 1 or kind == 3:
            dx = sums[body, 0] - m * xanchor[joint, 0]
            dy = sums[body, 1] - m * xanchor[joint, 1]
            dz = sums[body, 2] - m * xanchor[joint, 2]
            jac[0, dof] = (ay * dz - az * dy) / total
            jac[1, dof] = (az * dx - ax * dz) / total
            jac[2, dof] = (ax * dy - ay * dx) / total
        else:
            jac[0, dof] = m * ax / total
            jac[1, dof] = m * ay / total
            jac[2, dof] = m * az / total


@kernel
def frames_and_com(
    xpos, xmat, xanchor, xaxis, xipos, layout, placements, pairs, pose, jacobian,
    body_mass, parents, members, dofs, com, jac,
):  # fmt: skip
    """:func:`relative_frames` and :func:`subtree_com` (arguments as theirs) in one
    call, for a batch that holds the centre of mass too: a compiled call costs per
    call and per argument, and the two share four."""
    relative_frames(xpos, xmat, xanchor, xaxis, layout, placements, pairs, pose, jacobian)
    subtree_com(xipos, xmat, xanchor, xaxis, body_mass, parents, members, dofs, com, jac)


def subtree_bodies(model: mujoco.MjModel, root: int = ROOT) -> list[int]:
    """The bodies of the tree of ``root`` (by default body 1: the robot whose centre of
    mass :meth:`FrameRequests.add_com` gives), ``root`` first."""
    members = [root]
    for body in range(root + 1, model.nbody):
        parent = int(model.body_parentid[body])
        # A parent has a smaller id than its children: one pass finds the tree.
        if parent in members:
            members.append(body)
    return members


def robot_mass(model: mujoco.MjModel) -> float:
    """Mass of the robot whose centre of mass :meth:`FrameRequests.add_com` gives (the
    tree of body 1); 0 for a model with no body but the world."""
    return float(model.body_subtreemass[ROOT]) if model.nbody > ROOT else 0.0


class FrameBatch:
    """Poses and Jacobians of several frames in their references, evaluated together.

    Parameters
    ----------
    model
        The MuJoCo model.
    frames
        Every frame: a body id or a :class:`FramePoint`.
    references
        Every frame's reference: a body id (0, the world, for none) or a
        :class:`FramePoint`.
    com
        The index (among ``frames``) that holds the robot's centre of mass instead of
        a frame, if any (its frame and reference are then not read).
    oriented
        Per frame, whether its rotation and angular Jacobian are wanted (by default
        all); for the others only the position and its Jacobian are computed, and
        their rotations and angular Jacobians are not read.

    Attributes
    ----------
    pose, jacobian
        ``(n, 3, 4)``, :math:`[R \\mid p]` of every frame, and ``(n, 6, nv)``, its
        :math:`J` above its :math:`J_\\omega` (see the module's docstring); reused by
        every :meth:`evaluate`.
    positions, rotations, jacobians, angular_jacobians
        Views of them: ``(n, 3)``, ``(n, 3, 3)``, ``(n, 3, nv)``, ``(n, 3, nv)``.
    compiled
        Whether :meth:`evaluate` runs the compiled kernels (always, on MuJoCo's four
        joint types); ``False`` makes it use MuJoCo's own Jacobians (``mj_jac``,
        ``mj_jacSubtreeCom``), which need ``mj_comPos`` too.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frames: Sequence[int | FramePoint],
        references: Sequence[int | FramePoint],
        com: int | None = None,
        oriented: Sequence[bool] | None = None,
    ) -> None:
        self.model = model
        self.frames = [f if isinstance(f, FramePoint) else FramePoint(int(f)) for f in frames]
        self.references = [
            r if isinstance(r, FramePoint) else FramePoint(int(r)) for r in references
        ]
        self.com = com
        n, nv = len(self.frames), model.nv
        # One array each for the poses and the Jacobians, and views of them: the
        # kernel then takes few arguments (a compiled call costs per argument).
        self.pose = np.zeros((n, 3, 4))
        self.jacobian = np.zeros((n, 6, nv))
        self.positions = self.pose[:, :, 3]
        self.rotations = self.pose[:, :, :3]
        self.jacobians = self.jacobian[:, :3]
        self.angular_jacobians = self.jacobian[:, 3:]
        self.bodies = np.array([f.body for f in self.frames], dtype=np.int64)
        self._layout = np.zeros((n, 4), dtype=np.int64)
        self._placements = np.zeros((n, 2, 4, 3))
        for i, (frame, ref) in enumerate(zip(self.frames, self.references)):
            self._layout[i, :2] = frame.body, ref.body
            for side, part in enumerate((frame, ref)):
                self._placements[i, side, 0] = part.offset
                self._placements[i, side, 1:] = np.reshape(part.rotation, (3, 3))
                self._layout[i, 2 + side] = int(part.has_offset) | 2 * int(part.has_rotation)
            if oriented is not None and not oriented[i]:
                self._layout[i, 2] |= 8  # the position only: half the work
        # Every (frame, dof) pair that moves a frame relative to its reference, with
        # +1 for a dof on the frame's chain only and -1 on the reference's only; dofs
        # on both chains move the two rigidly.
        pairs = []
        for i, (frame, ref) in enumerate(zip(self.frames, self.references)):
            if i == com:
                continue
            chain = joint_chain(model, frame.body)
            above = joint_chain(model, ref.body)
            for dof in sorted(chain ^ above):
                pairs.append((i, dof, *_dof_motions(model, dof), 1 if dof in chain else -1))
        self._pairs = np.array(pairs, dtype=np.int64).reshape(-1, 7)
        if com is not None:
            self._layout[com] = 0, 0, 4, 0
            self.rotations[com] = np.eye(3)
            members = subtree_bodies(model, ROOT)
            tree = set(members)
            self._members = np.array(sorted(members, reverse=True), dtype=np.int64)
            self._com_dofs = np.array(
                [
                    (dof, *_dof_motions(model, dof))
                    for dof in range(nv)
                    if model.dof_bodyid[dof] in tree
                ],
                dtype=np.int64,
            ).reshape(-1, 5)
            self._com_position = self.pose[com, :, 3]
            self._com_jacobian = self.jacobian[com, :3]
            # The model's arrays, read once (views of its buffers: a mass the user
            # changes in place is seen).
            self._masses = model.body_mass
            self._parents = model.body_parentid
        self.compiled = True
        # The MjData arrays the kernels read, for the last data evaluated: MuJoCo's
        # bindings make a new array object at every attribute read, and an MjData's
        # buffers never move.
        self._read: tuple[mujoco.MjData | None, tuple[np.ndarray, ...]] = (None, ())
        self._jacp = np.zeros((3, nv))
        self._jacr = np.zeros((3, nv))
        self._jacp_ref = np.zeros((3, nv))
        self._jacr_ref = np.zeros((3, nv))

    def evaluate(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """``(positions (n, 3), jacobians (n, 3, nv))`` at ``data``'s kinematics, and
        :attr:`rotations` and :attr:`angular_jacobians` with them.

        ``data`` must have run ``mj_kinematics``, and also ``mj_comPos`` unless
        :attr:`compiled` (both as :meth:`mink.Configuration.update` does). The returned
        arrays are reused by the next call.
        """
        if not self.compiled:
            self._evaluate_by_mujoco(data)
            return self.positions, self.jacobians
        seen, arrays = self._read
        if seen is not data:
            arrays = (data.xpos, data.xmat, data.xanchor, data.xaxis, data.xipos)
            self._read = (data, arrays)
        xpos, xmat, xanchor, xaxis, xipos = arrays
        if self.com is None:
            relative_frames(
                xpos, xmat, xanchor, xaxis, self._layout, self._placements, self._pairs,
                self.pose, self.jacobian,
            )  # fmt: skip
        else:
            frames_and_com(
                xpos, xmat, xanchor, xaxis, xipos, self._layout, self._placements,
                self._pairs, self.pose, self.jacobian, self._masses, self._parents,
                self._members, self._com_dofs, self._com_position, self._com_jacobian,
            )  # fmt: skip
        return self.positions, self.jacobians

    def _evaluate_by_mujoco(self, data: mujoco.MjData) -> None:
        """The same quantities from MuJoCo's Jacobians (the reference the kernels are
        tested against)."""
        m = self.model
        for i, (frame, ref) in enumerate(zip(self.frames, self.references)):
            if i == self.com:
                mujoco.mj_jacSubtreeCom(m, data, self._jacp, ROOT)
                self.positions[i] = data.subtree_com[ROOT]
                self.jacobians[i] = self._jacp
                continue
            x, R = world_pose(data, frame)
            x_ref, R_ref = world_pose(data, ref)
            mujoco.mj_jac(m, data, self._jacp, self._jacr, x, frame.body)
            mujoco.mj_jac(m, data, self._jacp_ref, self._jacr_ref, x_ref, ref.body)
            self.positions[i] = relative_position(x, x_ref, R_ref)
            self.rotations[i] = R_ref.T @ R
            self.jacobians[i] = relative_jacobian(
                x, self._jacp, x_ref, R_ref, self._jacp_ref, self._jacr_ref
            )
            self.angular_jacobians[i] = R_ref.T @ (self._jacr - self._jacr_ref)


class FrameRequests:
    r"""The frames the tasks of a stack need, evaluated together in one pass.

    Tasks call :meth:`add` (and :meth:`add_com`) while their stack is laid out;
    :meth:`build` then makes one :class:`FrameBatch` of them all, and
    :meth:`evaluate` fills, at every step, row ``i`` of :attr:`positions`,
    :attr:`rotations`, :attr:`jacobians` and :attr:`angular_jacobians` for the
    ``i``-th request: the frame's origin :math:`p` and axes :math:`R` in its
    reference, :math:`\partial p/\partial q` and the Jacobian of the angular velocity
    of the frame relative to its reference, expressed in the reference frame (all
    ``(·, nv)``: columns are dofs, the tangent space). :attr:`pose` (``[R | p]``,
    ``(n, 3, 4)``) and :attr:`jacobian` (``(n, 6, nv)``, the linear rows above the
    angular ones) hold them all, for kernels that take both.

    Parameters
    ----------
    model
        The MuJoCo model.
    """

    _COM = "com"

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._index: dict[object, int] = {}
        self._oriented: set[int] = set()  # the requests that want rotations too
        self.batch: FrameBatch | None = None
        self.pose = np.zeros((0, 3, 4))
        self.jacobian = np.zeros((0, 6, model.nv))
        self.positions = self.pose[:, :, 3]
        self.rotations = self.pose[:, :, :3]
        self.jacobians = self.jacobian[:, :3]
        self.angular_jacobians = self.jacobian[:, 3:]

    def add(
        self,
        frame: int | FramePoint,
        reference: int | FramePoint | None = 0,
        offset: ArrayLike | None = None,
        orientation: bool = True,
    ) -> int:
        """Ask for ``frame`` in ``reference`` (0 or ``None``: the world); its index.

        Both are a body id or a :class:`FramePoint`; ``offset`` moves the frame's
        origin to that point of the frame (in its axes). Equal requests share one
        index. ``orientation=False`` asks for the position and its Jacobian only (the
        rotation and angular Jacobian are then not computed, unless another request
        of the same frame asks for them).
        """
        if self.batch is not None:
            raise RuntimeError("FrameRequests.add after build()")
        f = frame if isinstance(frame, FramePoint) else FramePoint(int(frame))
        if offset is not None:
            shift = np.asarray(_numbers(offset, (3,), "offset"))
            R = np.reshape(f.rotation, (3, 3))
            f = FramePoint.of(f.body, np.asarray(f.offset) + R @ shift, R)
        if reference is None:
            reference = 0
        r = reference if isinstance(reference, FramePoint) else FramePoint(int(reference))
        index = self._index.setdefault((f, r), len(self._index))
        if orientation:
            self._oriented.add(index)
        return index

    def add_com(self) -> int:
        """Ask for the robot's centre of mass (the tree of body 1, in the world, as
        ``data.subtree_com[1]``); its index (its rotation is the identity and its
        angular Jacobian zero)."""
        if self.batch is not None:
            raise RuntimeError("FrameRequests.add_com after build()")
        return self._index.setdefault(self._COM, len(self._index))

    def build(self) -> None:
        """Lay out the requested frames (once, after every task has asked)."""
        if self._index and self.batch is None:
            requests = list(self._index)
            com = self._index.get(self._COM)
            world = FramePoint(0)
            frames = [world if k == self._COM else k[0] for k in requests]  # type: ignore[index]
            references = [world if k == self._COM else k[1] for k in requests]  # type: ignore[index]
            oriented = [i in self._oriented for i in range(len(requests))]
            self.batch = FrameBatch(self.model, frames, references, com=com, oriented=oriented)
            self.pose, self.jacobian = self.batch.pose, self.batch.jacobian
            self.positions, self.jacobians = self.batch.positions, self.batch.jacobians
            self.rotations = self.batch.rotations
            self.angular_jacobians = self.batch.angular_jacobians

    @property
    def needs_com(self) -> bool:
        """Whether :meth:`evaluate` reads MuJoCo's Jacobians (which need ``mj_comPos``)."""
        return self.batch is not None and not self.batch.compiled

    def evaluate(self, data: mujoco.MjData) -> None:
        """Poses and Jacobians of every requested frame at ``data``'s kinematics."""
        if self.batch is not None:
            self.batch.evaluate(data)
