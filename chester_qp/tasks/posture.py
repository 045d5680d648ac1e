r"""The posture task: named joints toward values.

.. math:: e = q_S \ominus q_d,\quad J = S,\quad
          r = \Delta t\,\big(\dot q_d - \lambda\, e\big)

where :math:`S` selects the dofs of the named joints. On a hinge or a slide,
:math:`q_S \ominus q_d = q_S - q_d`; on a ball or free joint it is the difference on
the manifold, MuJoCo's ``mj_differentiatePos`` (the rotation's
:math:`\log(R_d^T R)` in the joint's local frame, and for a free joint the position
difference in the world), with :math:`J = S`, its first-order Jacobian (exact at
:math:`e = 0`, as mink's posture task). The report's elbow-down posture is every foot
joint toward :math:`-\pi/2`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from ..errors import TaskDefinitionError, UnknownNameError, as_number
from ..jit import kernel
from ..model.frames import FrameRequests
from ..model.robot import Robot
from .base import ModelNames, Task, TaskRows, finite_vector

__all__ = ["PostureRows", "PostureTask", "posture_rows"]

_DOFS = {1: 1, 4: 3, 7: 6}  # dofs of a joint by its number of coordinates in q
_UNIT = 1e-9  # how far from 1 a target quaternion's norm may be


@kernel
def posture_rows(qpos, coordinates, dofs, rows, cost, gain, target, velocity, dt, A, r, E):
    r"""The stack's rows of a posture task: row ``rows[i]`` selects dof ``dofs[i]``
    with weight :math:`c_i`, :math:`e_i = q_{k_i} - q_{d,i}` with :math:`k_i` the
    joint's coordinate in ``q`` (``coordinates[i]``), and

    .. math:: r_i = c_i\,\Delta t\,\big(\dot q_{d,i} - \lambda\, e_i\big).
    """
    for i in range(dofs.size):
        row = rows[i]
        error = qpos[coordinates[i]] - target[i]
        A[row, dofs[i]] = cost[i]
        E[row] = error
        r[row] = cost[i] * dt * (velocity[i] - gain * error)


class PostureTask(Task):
    r"""Drive named joints toward values.

    .. math:: e = q_S \ominus q_d,\quad J = S,\quad
              r = \Delta t\,\big(\dot q_d - \lambda\, e\big)

    where :math:`S` selects the dofs of the named joints (see the module docstring for
    ball and free joints).

    Parameters
    ----------
    targets
        ``{joint name: target}``: a number for a hinge or a slide, a unit quaternion
        (w, x, y, z) for a ball joint, a position and a unit quaternion (7 numbers)
        for a free joint.
    gain
        Gain :math:`\lambda` in 1/s (the report's λs = 10).
    cost
        Weight of the rows inside the level, one number or one per joint.
    name
        Name used in records.
    lower, upper
        Bounds on the joints' values (one number or one per joint; ``None`` for
        none): a band :math:`l \le q_S \le h` kept at the task's level (see
        :meth:`~chester_qp.tasks.Task.set_bounds`); hinges and slides only.
    track
        Whether the task also drives the joints toward ``targets`` (default: only
        without bounds).
    """

    dls_role = "posture"
    selects_joints = True
    linear = True

    def __init__(
        self,
        targets: Mapping[str, float],
        gain: float = 1.0,
        cost: float | Sequence[float] | np.ndarray = 1.0,
        name: str = "posture",
        lower: float | Sequence[float] | np.ndarray | None = None,
        upper: float | Sequence[float] | np.ndarray | None = None,
        track: bool | None = None,
    ) -> None:
        if not isinstance(targets, Mapping) or not targets:
            raise TaskDefinitionError(
                f"PostureTask {name!r}: targets must be a non-empty {{joint: value}} mapping"
            )
        self.joints = list(targets)
        # Coordinates and dofs of every joint, from the size of its target.
        sizes = [np.size(value) for value in targets.values()]
        bad = {j: s for j, s in zip(self.joints, sizes) if s not in _DOFS}
        if bad:
            raise TaskDefinitionError(
                f"PostureTask {name!r}: a target is 1 number (hinge, slide), 4 (a ball "
                f"joint's quaternion) or 7 (a free joint's position and quaternion); got {bad}"
            )
        self.coordinate_counts = sizes
        self._slices = np.cumsum([0, *sizes])
        super().__init__(name, sum(_DOFS[s] for s in sizes), gain, cost)
        # The velocity first: every new target is kept with it as the rows read them
        # (live_parameters).
        self._target_velocity = np.zeros(self.dim)
        self.target = np.concatenate([np.ravel(v) for v in targets.values()])
        self.names = ModelNames()
        self._dofs: np.ndarray | None = None
        if lower is not None or upper is not None or track is not None:
            self.set_bounds(lower, upper, track)

    def set_bounds(self, lower=None, upper=None, track=None) -> None:  # type: ignore[no-untyped-def]
        """Bound the joints' values (see :meth:`Task.set_bounds`); hinges and slides
        only: a ball or free joint has no value to bound."""
        if self.on_manifold and (lower is not None or upper is not None):
            raise TaskDefinitionError(
                f"PostureTask {self.name!r}: bounds are for hinges and slides; "
                "a ball or free joint has no value to bound"
            )
        super().set_bounds(lower, upper, track)

    def value_offset(self) -> np.ndarray:
        """The targets: the bounds are on the joints' values."""
        return self.target

    def set_target(
        self,
        values: Mapping[str, float] | Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """New targets, as ``{joint: target}`` for some joints or all coordinates in
        order (one number per hinge or slide, 4 per ball joint, 7 per free joint);
        ``velocity``, one per dof."""
        if isinstance(values, Mapping):
            unknown = [j for j in values if j not in self.joints]
            if unknown:
                raise UnknownNameError("joint of this posture", unknown[0], self.joints)
            target = self.target.copy()
            for joint, value in values.items():
                k = self.joints.index(joint)
                where = slice(self._slices[k], self._slices[k + 1])
                if self.coordinate_counts[k] == 1:
                    target[where] = as_number(value, f"{self.name}: {joint}")
                else:
                    target[where] = finite_vector(
                        value, self.coordinate_counts[k], f"{self.name}: {joint}"
                    )
            self.target = target
        else:
            self.target = values
        self.target_velocity = np.zeros(self.dim) if velocity is None else velocity

    @property
    def target(self) -> np.ndarray:
        """The targets :math:`q_d`: every joint's coordinates, in order."""
        return self._target

    @target.setter
    def target(self, values: Sequence[float] | np.ndarray) -> None:
        target = finite_vector(values, int(self._slices[-1]), f"{self.name}: targets")
        for k, count in enumerate(self.coordinate_counts):
            if count > 1:  # a quaternion ends every ball and free joint's coordinates
                quaternion = target[self._slices[k + 1] - 4 : self._slices[k + 1]]
                if abs(np.linalg.norm(quaternion) - 1.0) > _UNIT:
                    raise TaskDefinitionError(
                        f"{self.name}: the target quaternion of {self.joints[k]!r} must "
                        f"have norm 1 (within 1e-9), got {quaternion.tolist()}"
                    )
        self._target = target
        self.keep_live_target(target, self._target_velocity)

    @property
    def target_velocity(self) -> np.ndarray:
        r"""The targets' velocities :math:`\dot q_d`, one per joint."""
        return self._target_velocity

    @target_velocity.setter
    def target_velocity(self, values: Sequence[float] | np.ndarray) -> None:
        self._target_velocity = finite_vector(values, self.dim, f"{self.name}: target velocity")
        self.keep_live_target(self._target, self._target_velocity)

    def check(self, robot: Robot) -> None:
        """Check that every joint exists on the robot and its target fits its type."""
        for joint, count in zip(self.joints, self.coordinate_counts):
            if robot.joint_qpos(joint).size != count:
                raise TaskDefinitionError(
                    f"{self.name}: {joint!r} is a {robot.joint_type(joint)} joint with "
                    f"{robot.joint_qpos(joint).size} coordinates; its target has {count}"
                )

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """The dofs of the named joints."""
        return np.concatenate([robot.joint_dofs(j) for j in self.joints]).astype(int)

    def dofs(self, model: mujoco.MjModel) -> np.ndarray:
        """Dof indices (columns of ``Δq``) of the named joints' dofs, in order."""
        if self._dofs is None or self.names.model is not model:
            self._dofs = np.concatenate(
                [
                    self.names.resolve(model, "joint", j) + np.arange(_DOFS[count])
                    for j, count in zip(self.joints, self.coordinate_counts)
                ]
            )
        return self._dofs

    def coordinates(self, model: mujoco.MjModel) -> np.ndarray:
        """Indices in ``q`` of the named joints' coordinates, in order."""
        return np.concatenate(
            [
                self.names.resolve(model, "coordinate", j) + np.arange(count)
                for j, count in zip(self.joints, self.coordinate_counts)
            ]
        )

    @property
    def on_manifold(self) -> bool:
        """Whether a ball or free joint is among the named joints."""
        return any(count > 1 for count in self.coordinate_counts)

    def __repr__(self) -> str:
        targets = {
            joint: (float(self.target[a]) if b - a == 1 else self.target[a:b].tolist())
            for joint, a, b in zip(self.joints, self._slices[:-1], self._slices[1:])
        }
        return f"PostureTask({targets}, gain={self.gain})"


class PostureRows(TaskRows[PostureTask]):
    """Every posture task of a stack: constant selection rows, wanted changes from
    the joint values."""

    def __init__(
        self,
        tasks: Sequence[PostureTask],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        self._layout = [
            (
                task,
                start + np.arange(task.dim, dtype=np.int64),
                task.coordinates(model).astype(np.int64),
                task.dofs(model).astype(np.int64),
                np.ones(task.dim),
                task.on_manifold,  # fixed with the joints: laid out once
            )
            for task, start in zip(tasks, self.starts)
        ]
        # The last data's qpos: MuJoCo's bindings make a new array object at every
        # attribute read, and an MjData's buffers never move.
        self._qpos: tuple[mujoco.MjData | None, np.ndarray] = (None, np.zeros(0))

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The posture tasks' rows (see :class:`TaskRows`)."""
        data = configuration.data
        seen, qpos = self._qpos
        if seen is not data:
            qpos = data.qpos
            self._qpos = (data, qpos)
        for task, rows, coordinates, dofs, ones, on_manifold in self._layout:
            if on_manifold:
                _manifold_rows(
                    configuration.model,
                    qpos,
                    task,
                    rows,
                    coordinates,
                    dofs,
                    task.cost if weighted else ones,
                    dt,
                    A,
                    r,
                    E,
                )
                continue
            target, velocity, cost, gain = task.live_parameters()
            posture_rows(
                qpos,
                coordinates,
                dofs,
                rows,
                cost if weighted else ones,
                gain,
                target,
                velocity,
                dt,
                A,
                r,
                E,
            )


def _manifold_rows(model, qpos, task, rows, coordinates, dofs, cost, dt, A, r, E) -> None:
    r"""A posture with ball or free joints: :math:`e = q_S \ominus q_d` by MuJoCo's
    ``mj_differentiatePos``, then the rows as for any posture."""
    target = qpos.copy()
    target[coordinates] = task.target
    difference = np.empty(model.nv)
    mujoco.mj_differentiatePos(model, difference, 1.0, target, qpos)
    error = difference[dofs]
    A[rows, dofs] = cost
    E[rows] = error
    r[rows] = cost * dt * (task.target_velocity - task.gain * error)


PostureTask.rows_type = PostureRows
