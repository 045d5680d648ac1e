r"""The frame task: the position and the orientation of a frame in another frame, on
chosen axes of each.

With :math:`p, R` the origin and axes of ``frame`` in ``relative_to`` (the world for
``None``), :math:`p_d, R_d` their targets and :math:`v_d, \omega_d` the target's
velocity and angular velocity, both in the reference frame
(:math:`\dot R_d = [\omega_d]_\times R_d`):

.. math::

    e_p = S_p\,(p - p_d),\qquad J_p = S_p\,\partial p/\partial q,\qquad
    r_p = \Delta t\,\big(S_p v_d - \lambda e_p\big),

    e_R = S_R \log(R_d^T R),\qquad J_R = S_R\, M J_\omega,\qquad
    r_R = \Delta t\,\big(S_R\, M \omega_d - \lambda e_R\big),\qquad
    M = J_r^{-1}\big(\log(R_d^T R)\big)\, R^T,

where :math:`\log` is SO(3)'s logarithm (:func:`so3_log`), :math:`J_r^{-1}` the
inverse of its right Jacobian (:func:`right_jacobian_inverse`), :math:`J_\omega` the
Jacobian of the frame's angular velocity relative to the reference, in the
reference's axes (:class:`~chester_qp.model.frames.FrameRequests`), and
:math:`S_p, S_R` select ``axes`` and ``orientation_axes``.

The rotation vector :math:`\log(R_d^T R)` (the rotation from the target to the
frame, axis times angle) has the same coordinates in the frame's axes and in the
target's; :math:`R^T J_\omega` is the frame's angular velocity in its own axes, and
:math:`\frac{d}{dt}\log(R_d^T R) = J_r^{-1} R^T (\omega - \omega_d)` with
:math:`\omega = J_\omega \dot q`, exactly: so :math:`J_R` is the error's exact
Jacobian and :math:`M\omega_d` its rate due to the target's motion, and the rows ask
for :math:`\dot e_R = -\lambda e_R`.

mink's ``FrameTask`` has the same orientation rows with the opposite sign (its error
is :math:`\log(R^T R_d) = -\log(R_d^T R)`, and its Jacobian the negative of
:math:`J_R`): both give the same least-squares term, the same step. Its position
rows differ: mink's position error is the translation of the SE(3) logarithm, in the
frame's own axes; here it is :math:`p - p_d` in the reference frame, as a
:class:`~chester_qp.PointTask`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import methodcaller

import mink
import mujoco
import numpy as np

from ..errors import InvalidInputError, TaskDefinitionError, as_numbers
from ..jit import kernel
from ..model.frames import FramePoint, FrameRequests, moving_dofs, resolve_frame, world_pose
from ..model.robot import Robot
from .base import Task, TaskRows
from .point import FLOAT64, STILL, TARGET_BOUND, axes_of, axis_values, float_vector, target_on_axes

__all__ = [
    "FrameRows",
    "FrameTask",
    "frame_rows",
    "frame_target",
    "is_rotation",
    "orientation_maps",
    "orientation_row",
    "position_row",
    "right_jacobian_inverse",
    "rotation_target",
    "so3_log",
]

UNIT = 1e-9  # how far from a rotation (orthonormal, det 1) or a unit quaternion a target may be
_SMALL_SIN = 1e-6  # below it, θ/sin θ by its series (exact to round-off)
_SMALL_ANGLE = 1e-2  # below it, the coefficient of [e]×² in Jr⁻¹ by its series
_NDARRAY = np.ndarray
_LIVE = methodcaller("live_parameters")  # every task's (p_d, R_d, v_d, ω_d, W, λ)


@kernel
def so3_log(E, out):
    r"""The rotation vector of a rotation: ``out`` :math:`= \theta n` with
    :math:`E = \exp([\theta n]_\times)`, :math:`\theta \in [0, \pi]`. NumPy:
    ``scipy.spatial.transform.Rotation.from_matrix(E).as_rotvec()``.

    With :math:`v = \frac12 (E_{21} - E_{12}, E_{02} - E_{20}, E_{10} - E_{01}) =
    \sin\theta\, n` and :math:`\cos\theta = (\mathrm{tr} E - 1)/2`: for
    :math:`\cos\theta > 0`, :math:`\theta v / \sin\theta`; otherwise (near
    :math:`\pi`, where :math:`v` vanishes) the axis from the symmetric part,
    :math:`\frac12(E + E^T) - \cos\theta\, I = (1 - \cos\theta)\, n n^T`, its sign
    from :math:`v`. Accurate to round-off at every angle.
    """
    c = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    vx = 0.5 * (E[2, 1] - E[1, 2])
    vy = 0.5 * (E[0, 2] - E[2, 0])
    vz = 0.5 * (E[1, 0] - E[0, 1])
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    theta = math.atan2(s, c)
    if c > 0.0:
        # θ/sin θ, with sin θ = s: arcsin(s)/s = 1 + s²/6 + 3s⁴/40 + … near 0.
        factor = 1.0 + s * s / 6.0 if s < _SMALL_SIN else theta / s
        out[0], out[1], out[2] = factor * vx, factor * vy, factor * vz
        return
    k = 0
    best = E[0, 0] - c
    for i in range(1, 3):
        if E[i, i] - c > best:
            k, best = i, E[i, i] - c
    norm = math.sqrt(best * (1.0 - c))
    nx = (0.5 * (E[0, k] + E[k, 0]) - (c if k == 0 else 0.0)) / norm
    ny = (0.5 * (E[1, k] + E[k, 1]) - (c if k == 1 else 0.0)) / norm
    nz = (0.5 * (E[2, k] + E[k, 2]) - (c if k == 2 else 0.0)) / norm
    if nx * vx + ny * vy + nz * vz < 0.0:
        nx, ny, nz = -nx, -ny, -nz
    out[0], out[1], out[2] = theta * nx, theta * ny, theta * nz


@kernel
def right_jacobian_inverse(e, out):
    r"""The inverse of SO(3)'s right Jacobian at the rotation vector ``e``:

    .. math:: J_r^{-1}(e) = I + \tfrac12 [e]_\times + \beta\,[e]_\times^2,\qquad
              \beta = \frac{1}{\theta^2} - \frac{\cot(\theta/2)}{2\theta}
              \;\big(= \tfrac1{12} + \tfrac{\theta^2}{720} + \tfrac{\theta^4}{30240}
              + \dots\big),

    :math:`\theta = \|e\| < 2\pi`, so that :math:`\frac{d}{dt}\log(E) = J_r^{-1}
    (\log E)\,\omega` when :math:`\dot E = E [\omega]_\times`."""
    x, y, z = e[0], e[1], e[2]
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE * _SMALL_ANGLE:
        beta = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        theta = math.sqrt(t2)
        half = 0.5 * theta
        beta = 1.0 / t2 - math.cos(half) / (2.0 * theta * math.sin(half))
    # [e]×² = e eᵀ − θ² I
    out[0, 0] = 1.0 + beta * (x * x - t2)
    out[1, 1] = 1.0 + beta * (y * y - t2)
    out[2, 2] = 1.0 + beta * (z * z - t2)
    out[0, 1] = -0.5 * z + beta * x * y
    out[1, 0] = 0.5 * z + beta * x * y
    out[0, 2] = 0.5 * y + beta * x * z
    out[2, 0] = -0.5 * y + beta * x * z
    out[1, 2] = -0.5 * x + beta * y * z
    out[2, 1] = 0.5 * x + beta * y * z


@kernel
def orientation_maps(pose, layout, parameters, errors, maps):
    r"""Every oriented frame task's orientation error and its map to the rows: for task
    :math:`k` on frame :math:`f`, ``errors[k]`` :math:`= e_R = \log(R_d^T R_f)` and
    ``maps[k]`` :math:`= M = J_r^{-1}(e_R)\,R_f^T`; tasks without orientation rows
    (``layout[k, 1] == 0``) are left as they are.

    Parameters
    ----------
    pose
        The frames' ``[R | p]`` ``(n, 3, 4)``.
    layout
        ``(T, 2)`` ints: every task's frame index, and 1 if it has orientation rows.
    parameters
        Tuple of every task's ``(p_d, R_d, v_d, ω_d, c, λ)`` (see :func:`frame_rows`),
        of which :math:`R_d` ``(3, 3)`` is read.
    errors, maps
        ``(T, 3)`` and ``(T, 3, 3)``, written.
    """
    relative = np.empty((3, 3))
    inverse = np.empty((3, 3))
    for k in range(layout.shape[0]):
        if layout[k, 1] == 0:
            continue
        f = layout[k, 0]
        target = parameters[k][1]
        for a in range(3):  # R_dᵀ R
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += target[c, a] * pose[f, c, b]
                relative[a, b] = s
        so3_log(relative, errors[k])
        right_jacobian_inverse(errors[k], inverse)
        for a in range(3):  # Jr⁻¹(e) Rᵀ
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += inverse[a, c] * pose[f, b, c]
                maps[k, a, b] = s


@kernel
def position_row(pose, jacobian, f, a, target, velocity, cost, gain, dt, A, r, E, row):
    r"""One position row of a frame task on frame :math:`f`, axis :math:`a`:
    :math:`e = p_{f,a} - p_{d,a}`, :math:`A = c\,J_{f,a}`,
    :math:`r = c\,\Delta t\,(v_{d,a} - \lambda e)`."""
    error = pose[f, a, 3] - target
    E[row] = error
    r[row] = cost * dt * (velocity - gain * error)
    for col in range(A.shape[1]):
        A[row, col] = cost * jacobian[f, a, col]


@kernel
def orientation_row(jacobian, f, error, map_row, w, cost, gain, dt, A, r, E, row):
    r"""One orientation row of a frame task on frame :math:`f`, from its error
    :math:`e = e_{R,a}` and its row :math:`m = M_a` of :func:`orientation_maps`:
    :math:`A = c\,m J_{\omega,f}`, :math:`r = c\,\Delta t\,(m \omega_d - \lambda e)`."""
    m0, m1, m2 = map_row[0], map_row[1], map_row[2]
    E[row] = error
    r[row] = cost * dt * (m0 * w[0] + m1 * w[1] + m2 * w[2] - gain * error)
    for col in range(A.shape[1]):
        A[row, col] = cost * (
            m0 * jacobian[f, 3, col] + m1 * jacobian[f, 4, col] + m2 * jacobian[f, 5, col]
        )


@kernel
def frame_rows(pose, jacobian, layout, rows, parameters, weighted, dt, A, r, E):
    r"""The stack's rows of frame tasks: every task's orientation error and map
    (:func:`orientation_maps`), then each row, a position row (:func:`position_row`)
    or an orientation row (:func:`orientation_row`).

    Parameters
    ----------
    pose, jacobian
        The frames' ``[R | p]`` ``(n, 3, 4)`` and Jacobians ``(n, 6, nv)`` (linear
        rows, then angular), from :class:`~chester_qp.model.frames.FrameRequests`.
    layout
        ``(T, 2)`` ints: every task's frame index, and 1 if it has orientation rows.
    rows
        ``(R, 6)`` ints: task ``k``, kind (0 position, 1 orientation), axis ``a``,
        index in the task's position target (position rows), index in the task's
        costs, the row of the stack.
    parameters
        Tuple of every task's ``(p_d, R_d, v_d, ω_d, c, λ)``: :math:`p_d` and
        :math:`v_d` on its axes, :math:`R_d` ``(3, 3)``, :math:`\omega_d` ``(3,)``, its
        costs (one per row) and gain (:meth:`~chester_qp.tasks.Task.live_parameters`).
    weighted
        Whether the rows are weighted by the costs (1 otherwise).
    dt
        The step.
    A, r, E
        The stack's rows, wanted changes and errors, written on the rows named.
    """
    tasks = layout.shape[0]
    errors = np.zeros((tasks, 3))
    maps = np.zeros((tasks, 3, 3))
    orientation_maps(pose, layout, parameters, errors, maps)
    for m in range(rows.shape[0]):
        k, kind, a, local, slot, row = (
            rows[m, 0],
            rows[m, 1],
            rows[m, 2],
            rows[m, 3],
            rows[m, 4],
            rows[m, 5],
        )
        f = layout[k, 0]
        position, _, velocity, w, cost, gain = parameters[k]
        c = cost[slot] if weighted else 1.0
        if kind == 0:
            target, speed = position[local], velocity[local]
            position_row(pose, jacobian, f, a, target, speed, c, gain, dt, A, r, E, row)
        else:
            orientation_row(jacobian, f, errors[k, a], maps[k, a], w, c, gain, dt, A, r, E, row)


@kernel
def frame_target(position, velocity, orientation, angular_velocity, axes, p, v, R, w):
    r"""A frame task's target, checked and converted in one pass: :math:`p_d` and
    :math:`v_d` on the task's ``axes`` (as :func:`~chester_qp.tasks.point.target_on_axes`,
    ``velocity`` of size 0 for a still target), :math:`R_d` = ``orientation`` (a
    rotation to :data:`UNIT`, :func:`is_rotation`) and :math:`\omega_d` =
    ``angular_velocity`` (3 values within ±1e150, or size 0: still) into ``p``, ``v``,
    ``R`` and ``w``. Returns ``False`` when a size does not fit or a value is not
    finite, out of bounds or not a rotation; the outputs are then undefined."""
    if not target_on_axes(position, velocity, axes, p, v):
        return False
    if angular_velocity.size == 0:
        w[:] = 0.0
    elif angular_velocity.size == 3:
        for i in range(3):
            value = angular_velocity[i]
            if not abs(value) <= TARGET_BOUND:  # NaN fails too
                return False
            w[i] = value
    else:
        return False
    if not is_rotation(orientation, UNIT):
        return False
    for a in range(3):
        for b in range(3):
            R[a, b] = orientation[a, b]
    return True


@kernel
def is_rotation(R, tolerance):
    r"""Whether the 3×3 ``R`` is a rotation: finite, :math:`\max |R^T R - I| \le`
    ``tolerance`` and :math:`|\det R - 1| \le` ``tolerance`` (a NaN fails)."""
    for a in range(3):
        for b in range(3):
            s = R[0, a] * R[0, b] + R[1, a] * R[1, b] + R[2, a] * R[2, b]
            if not abs(s - (1.0 if a == b else 0.0)) <= tolerance:
                return False
    det = (
        R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
        - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
        + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0])
    )
    return abs(det - 1.0) <= tolerance


def rotation_target(value: object, what: str) -> np.ndarray:
    """A target orientation as a new 3×3 rotation matrix: from a 3×3 rotation matrix
    (orthonormal with determinant 1, to 1e-9) or a unit quaternion (w, x, y, z) (norm
    1 to 1e-9, then normalised); an :class:`~chester_qp.errors.InvalidInputError`
    starting with ``what`` otherwise."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"{what} must be a 3x3 rotation matrix or a unit quaternion (w, x, y, z), got {value!r}"
        ) from None
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(f"{what} must be finite, got {array.tolist()}")
    if array.shape == (4,):
        norm = float(np.linalg.norm(array))
        if abs(norm - 1.0) > UNIT:
            raise InvalidInputError(
                f"{what}: a quaternion (w, x, y, z) must have norm 1 (within 1e-9), got norm "
                f"{norm!r} for {array.tolist()}"
            )
        matrix = np.empty(9)
        mujoco.mju_quat2Mat(matrix, array / norm)
        return matrix.reshape(3, 3)
    if array.shape == (3, 3):
        deviation = float(np.max(np.abs(array.T @ array - np.eye(3))))
        if deviation > UNIT:
            raise InvalidInputError(
                f"{what}: a rotation matrix must be orthonormal (RᵀR = I within 1e-9), got "
                f"max |RᵀR - I| = {deviation:.3g}"
            )
        det = float(np.linalg.det(array))
        if abs(det - 1.0) > UNIT:
            raise InvalidInputError(
                f"{what}: a rotation matrix must have determinant 1 (within 1e-9), got "
                f"{det:.12g} (a reflection)"
            )
        return np.ascontiguousarray(array)
    raise InvalidInputError(
        f"{what} must be a 3x3 rotation matrix or a unit quaternion (w, x, y, z), got shape "
        f"{array.shape}"
    )


class FrameTask(Task):
    r"""Position and orientation of a frame in another frame, on chosen axes of each.

    .. math::

        e = \begin{bmatrix} S_p\,(p - p_d) \\ S_R \log(R_d^T R) \end{bmatrix},\quad
        J = \begin{bmatrix} S_p\,\partial p/\partial q \\
        S_R\, J_r^{-1}(\log(R_d^T R))\, R^T J_\omega \end{bmatrix},\quad
        r = \Delta t \begin{bmatrix} S_p v_d \\ S_R\, J_r^{-1} R^T \omega_d
        \end{bmatrix} - \Delta t\,\lambda\, e

    with :math:`p, R` the origin and axes of ``frame`` in ``relative_to``, the
    orientation error the rotation vector from the target to the frame (in the
    frame's own axes, which are also the target's), :math:`J_\omega` the Jacobian of
    the frame's angular velocity relative to the reference, in the reference's axes,
    and :math:`v_d, \omega_d` the target's velocity and angular velocity in the
    reference frame. :math:`J` is the error's exact Jacobian (see the module
    docstring); its orientation rows are those of mink's ``FrameTask`` with the
    opposite sign (mink's error is :math:`\log(R^T R_d)`), the same least-squares
    term.

    Parameters
    ----------
    frame
        The frame controlled: a body or a site of the model (a body's name is taken
        first).
    relative_to
        The frame (body or site) the pose is measured and expressed in; ``None`` for
        the world.
    axes
        The position's coordinates controlled, a subset of ``"xyz"`` in order; ``""``
        for none.
    orientation_axes
        The coordinates of the rotation vector :math:`\log(R_d^T R)` controlled (in
        the frame's axes), a subset of ``"xyz"`` in order; ``""`` for none. Not both
        empty.
    gain
        Feedback gain :math:`\lambda` in 1/s, for both.
    cost
        Weight of the rows inside the level: with ``orientation_cost=None``, one
        number for every row or one per row (position axes, then orientation axes);
        otherwise one number or one per position axis.
    orientation_cost
        Weight of the orientation rows, one number or one per orientation axis;
        ``None`` takes it from ``cost``.
    name
        Name used in records; defaults to ``frame`` without a trailing ``_link``.
    """

    reports_condition = True

    def __init__(
        self,
        frame: str,
        relative_to: str | None = None,
        axes: str = "xyz",
        orientation_axes: str = "xyz",
        gain: float = 1.0,
        cost: float | Sequence[float] | np.ndarray = 1.0,
        orientation_cost: float | Sequence[float] | np.ndarray | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(frame, str) or not (relative_to is None or isinstance(relative_to, str)):
            raise TaskDefinitionError(
                f"FrameTask: frame and relative_to must be frame names (relative_to may be "
                f"None, the world); got {frame!r} and {relative_to!r}"
            )
        label = f"FrameTask({frame!r})"
        self.axis_indices = axes_of(axes, f"{label}: axes", allow_empty=True)
        self.orientation_indices = axes_of(
            orientation_axes, f"{label}: orientation_axes", allow_empty=True
        )
        if not axes and not orientation_axes:
            raise TaskDefinitionError(
                f"{label}: axes and orientation_axes are both empty, so the task has no "
                "rows; give a subset of 'xyz' to one of them at least"
            )
        self.frame = frame
        self.relative_to = relative_to
        self.axes = axes
        self.orientation_axes = orientation_axes
        n_position, n_orientation = len(axes), len(orientation_axes)
        if orientation_cost is not None:
            cost = np.concatenate(
                [
                    as_numbers(cost, n_position, f"{label}: cost", TaskDefinitionError, 0.0),
                    as_numbers(
                        orientation_cost,
                        n_orientation,
                        f"{label}: orientation_cost",
                        TaskDefinitionError,
                        0.0,
                    ),
                ]
            )
        default = frame[: -len("_link")] if frame.endswith("_link") else frame
        super().__init__(name or default, n_position + n_orientation, gain, cost)
        self._target_position: np.ndarray | None = None if n_position else np.zeros(0)
        self._target_rotation: np.ndarray | None = None if n_orientation else np.eye(3)
        self._target_velocity = np.zeros(n_position)
        self._target_angular_velocity = np.zeros(3)
        # Every new target is kept as the rows read it (live_parameters): one tuple per
        # task and step for the stack's kernel. Until both parts are set the task is
        # not evaluated (missing_target), so zeros stand for the ones not set yet.
        self._keep_live()
        self._frames: tuple[mujoco.MjModel, FramePoint, FramePoint] | None = None

    def _keep_live(self) -> None:
        """Keep the targets as the rows read them, ``(p_d, R_d, v_d, ω_d)``."""
        p, R = self._target_position, self._target_rotation
        self.keep_live(
            np.zeros(self.axis_indices.size) if p is None else p,
            np.eye(3) if R is None else R,
            self._target_velocity,
            self._target_angular_velocity,
        )

    # -- targets ---------------------------------------------------------------------

    def set_target(
        self,
        position: Sequence[float] | np.ndarray | None = None,
        orientation: Sequence[float] | Sequence[Sequence[float]] | np.ndarray | None = None,
        velocity: Sequence[float] | np.ndarray | None = None,
        angular_velocity: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        r"""Set the target pose and its velocities (feedforward), in ``relative_to``.

        Parameters
        ----------
        position
            :math:`p_d`, on the task's axes or as a full ``(3,)`` vector; ``None``
            keeps the position target (and its velocity) as it is.
        orientation
            :math:`R_d`: a 3×3 rotation matrix (the frame's axes in the reference's,
            column by column) or a unit quaternion (w, x, y, z); ``None`` keeps the
            orientation target (and its angular velocity) as it is.
        velocity
            :math:`v_d`, on the task's axes or ``(3,)``, given with ``position``;
            ``None``: a still position target.
        angular_velocity
            :math:`\omega_d` ``(3,)``, in the reference's axes
            (:math:`\dot R_d = [\omega_d]_\times R_d`), given with ``orientation``;
            ``None``: a still orientation target.
        """
        if position is None and orientation is None:
            raise InvalidInputError(
                f"{self.name}: set_target needs a position, an orientation or both"
            )
        if self._set_from_arrays(position, orientation, velocity, angular_velocity):
            return
        if velocity is not None and position is None:
            raise InvalidInputError(
                f"{self.name}: a velocity is given with the position it is the velocity of"
            )
        if angular_velocity is not None and orientation is None:
            raise InvalidInputError(
                f"{self.name}: an angular velocity is given with the orientation it is the "
                "angular velocity of"
            )
        # Everything is checked before anything is set: a refused call changes nothing.
        if position is not None:
            p = self._on_axes(position, "target position")
            v = (
                np.zeros(self.axis_indices.size)
                if velocity is None
                else self._on_axes(velocity, "target velocity")
            )
        if orientation is not None:
            R = rotation_target(orientation, f"{self.name}: target orientation")
            w = (
                np.zeros(3)
                if angular_velocity is None
                else axis_values(
                    angular_velocity,
                    np.arange(3),
                    "xyz",
                    f"{self.name}: target angular velocity",
                )
            )
        if position is not None:
            self._target_position, self._target_velocity = p, v
        if orientation is not None:
            self._target_rotation, self._target_angular_velocity = R, w
        self._keep_live()

    def _set_from_arrays(
        self, position: object, orientation: object, velocity: object, angular_velocity: object
    ) -> bool:
        """The common call, a position and a rotation matrix with their velocities as
        float arrays, checked and converted in one compiled pass (:func:`frame_target`);
        ``False`` (nothing set) for anything else or any value :meth:`set_target`'s
        general path must name."""
        if not (
            float_vector(position)
            and type(orientation) is _NDARRAY
            and orientation.dtype is FLOAT64
            and orientation.shape == (3, 3)
        ):
            return False
        if velocity is None:
            velocity = STILL
        elif not (float_vector(velocity) and velocity.size):
            return False
        if angular_velocity is None:
            angular_velocity = STILL
        elif not float_vector(angular_velocity):
            return False
        n = self.axis_indices.size
        p, v, R, w = np.empty(n), np.empty(n), np.empty((3, 3)), np.empty(3)
        if not frame_target(position, velocity, orientation, angular_velocity,
                            self.axis_indices, p, v, R, w):  # fmt: skip
            return False
        self._target_position, self._target_velocity = p, v
        self._target_rotation, self._target_angular_velocity = R, w
        self.keep_live(p, R, v, w)
        return True

    def set_target_from_configuration(self, configuration: mink.Configuration) -> None:
        """Set the target to the frame's pose at the configuration, still."""
        p, R = self.pose(configuration)
        self.set_target(p, R)

    def _on_axes(self, value: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
        return axis_values(value, self.axis_indices, self.axes, f"{self.name}: {what}")

    @property
    def target_position(self) -> np.ndarray | None:
        """The target :math:`p_d` on the task's axes (``None`` until set)."""
        return self._target_position

    @property
    def target_rotation(self) -> np.ndarray | None:
        """The target :math:`R_d` (3×3, ``None`` until set)."""
        return self._target_rotation

    @property
    def target_velocity(self) -> np.ndarray:
        """The target's velocity :math:`v_d` on the task's position axes."""
        return self._target_velocity

    @property
    def target_angular_velocity(self) -> np.ndarray:
        r"""The target's angular velocity :math:`\omega_d` ``(3,)``, in the reference's
        axes."""
        return self._target_angular_velocity

    def missing_target(self) -> str | None:
        """Why the task cannot be evaluated yet, or ``None``."""
        if self._target_position is not None and self._target_rotation is not None:
            return None  # the case of every step: answered without building the list
        missing = [
            part
            for part, target in (
                ("position", self._target_position),
                ("orientation", self._target_rotation),
            )
            if target is None
        ]
        if not missing:
            return None
        return f"set_target({', '.join(f'{m}=...' for m in missing)}) was never called"

    # -- the model -------------------------------------------------------------------

    def check(self, robot: Robot) -> None:
        """Check that both frames exist on the robot."""
        self.frame_points(robot.mj_model)

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """The dofs that move ``frame`` relative to ``relative_to``: those on the chain
        of one of the two bodies, not on both."""
        frame, ref = self.frame_points(robot.mj_model)
        return np.array(moving_dofs(robot.mj_model, frame.body, ref.body), dtype=int)

    def frame_points(self, model: mujoco.MjModel) -> tuple[FramePoint, FramePoint]:
        """The frame and its reference on ``model`` (the world's frame, body 0, for
        none)."""
        if self._frames is None or self._frames[0] is not model:
            frame = resolve_frame(model, self.frame)
            ref = (
                FramePoint(0)
                if self.relative_to is None
                else resolve_frame(model, self.relative_to)
            )
            self._frames = (model, frame, ref)
        return self._frames[1], self._frames[2]

    def pose(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` and rotation ``(3, 3)`` of the frame in ``relative_to`` at
        the configuration."""
        frame, ref = self.frame_points(configuration.model)
        x, R = world_pose(configuration.data, frame)
        x_ref, R_ref = world_pose(configuration.data, ref)
        return R_ref.T @ (x - x_ref), R_ref.T @ R

    def __repr__(self) -> str:
        return (
            f"FrameTask({self.frame!r}, relative_to={self.relative_to!r}, axes={self.axes!r}, "
            f"orientation_axes={self.orientation_axes!r}, gain={self.gain}, name={self.name!r})"
        )


class FrameRows(TaskRows[FrameTask]):
    """Every frame task of a stack, evaluated by one :func:`frame_rows` call."""

    def __init__(
        self,
        tasks: Sequence[FrameTask],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        self._layout = np.array(
            [
                (frames.add(*task.frame_points(model)), int(task.orientation_indices.size > 0))
                for task in tasks
            ],
            dtype=np.int64,
        ).reshape(-1, 2)
        rows = []
        for k, (task, start) in enumerate(zip(tasks, self.starts)):
            n = task.axis_indices.size
            for local, axis in enumerate(task.axis_indices):
                rows.append((k, 0, axis, local, local, start + local))
            for local, axis in enumerate(task.orientation_indices):
                rows.append((k, 1, axis, 0, n + local, start + n + local))
        self._rows = np.array(rows, dtype=np.int64).reshape(-1, 6)

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The frame tasks' rows (see :class:`TaskRows`)."""
        # Targets, gains and costs are read at every step: a user may retune a task
        # live. (set_target and the properties checked them when they were set, and
        # keep them as one tuple per task.)
        frame_rows(
            frames.pose,
            frames.jacobian,
            self._layout,
            self._rows,
            tuple(map(_LIVE, self.tasks)),
            weighted,
            dt,
            A,
            r,
            E,
        )


FrameTask.rows_type = FrameRows
