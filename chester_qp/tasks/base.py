r"""Tasks: what the controller tries to achieve, each a :class:`mink.Task`.

Every task gives rows :math:`J` and a wanted change :math:`r` per control step,
:math:`J\,\Delta q \approx r`. The tasks here add what mink's do not have: a position
on a subset of axes relative to any frame, with a feedforward velocity, and gains in
the units of continuous-time control (:math:`\lambda` in 1/s), so that

.. math:: r = \Delta t\,\big(v_d + \lambda\,(x_d - x(q))\big).

Any other :class:`mink.Task` can stand beside them in a level; its rows are
:math:`\mathrm{cost}\odot J` and :math:`-\mathrm{cost}\odot(\alpha\,e)` as mink defines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mink
import mujoco
import numpy as np
from mink.exceptions import IntegrationTimestepNotSet

from ..errors import (
    InvalidInputError,
    TaskDefinitionError,
    UnknownNameError,
    as_number,
    as_numbers,
)
from ..kernels import TARGET_BOUND, target_on_axes
from ..model.robot import Robot, relative_jacobian

__all__ = ["PointTask", "PostureTask", "RateTask", "task_name", "task_rows", "validate_task"]

_AXES = "xyz"
_FLOAT = np.dtype(float)
_STILL = np.zeros(0)  # no velocity given: a still target


def _float_vector(value: object) -> bool:
    """Whether ``value`` is a 1-D float64 NumPy array (what the compiled path takes)."""
    return type(value) is np.ndarray and value.dtype == _FLOAT and value.ndim == 1


def _check_gain(gain: float, task: str) -> float:
    return as_number(gain, f"{task}: gain (a rate in 1/s)", TaskDefinitionError, minimum=0.0)


def _check_cost(cost: float | Sequence[float], size: int, task: str) -> np.ndarray:
    return as_numbers(cost, size, f"{task}: cost", TaskDefinitionError, minimum=0.0)


def _finite_vector(value: object, size: int, what: str) -> np.ndarray:
    """A new float array of ``size`` finite values (a copy: callers may reuse theirs)."""
    try:
        array = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,):
        raise InvalidInputError(f"{what} must have {size} values, got shape {np.shape(value)}")
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(f"{what} must be finite, got {array}")
    return array


class _ModelNames:
    """Resolves frame and joint names against a MuJoCo model, once per model."""

    def __init__(self) -> None:
        self._model: mujoco.MjModel | None = None
        self._cache: dict[tuple[str, str], int] = {}

    def resolve(self, model: mujoco.MjModel, kind: str, name: str) -> int:
        if model is not self._model:
            self._model, self._cache = model, {}
        key = (kind, name)
        found = self._cache.get(key)
        if found is None:
            obj = mujoco.mjtObj.mjOBJ_BODY if kind == "frame" else mujoco.mjtObj.mjOBJ_JOINT
            found = mujoco.mj_name2id(model, obj, name)
            if found < 0:
                count = model.nbody if kind == "frame" else model.njnt
                names = [mujoco.mj_id2name(model, obj, i) or "" for i in range(count)]
                raise UnknownNameError(kind, name, names)
            if kind == "joint":
                found = int(model.jnt_dofadr[found])
            self._cache[key] = found
        return found


class RateTask(mink.Task):
    r"""A mink task whose gain is a rate :math:`\lambda` (1/s) and whose target may
    move: over a step :math:`\Delta t` it wants :math:`r = \Delta t\,(v_d - \lambda e)`.

    Subclasses give ``compute_error`` and ``compute_jacobian`` (mink's interface),
    ``name``, ``dim`` (set before this class's ``__init__`` runs) and the attributes
    ``target_velocity`` and ``dt``. ``gain`` and ``cost`` are checked whenever they
    are set, also live between steps: a gain is one number ≥ 0, a cost one number or
    ``dim`` numbers ≥ 0 (kept as ``dim`` floats).
    """

    dt: float | None
    target_velocity: np.ndarray
    name: str

    @property
    def gain(self) -> float:
        r"""Feedback rate :math:`\lambda` in 1/s."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = _check_gain(value, f"{type(self).__name__} {self.name!r}")

    @property
    def cost(self) -> np.ndarray:
        """Weight of every row, ``(dim,)``."""
        return self._cost

    @cost.setter
    def cost(self, value: float | Sequence[float]) -> None:
        self._cost = _check_cost(value, self.dim, f"{type(self).__name__} {self.name!r}")

    def set_dt(self, dt: float) -> None:
        """Time step used when mink's own solver asks this task for its residual."""
        self.dt = float(dt)

    def rows(self, configuration: mink.Configuration, dt: float) -> tuple[np.ndarray, np.ndarray]:
        r"""Cost-weighted rows and wanted change, :math:`(WJ,\ W r)`, for a step of ``dt``."""
        wanted = dt * (self.target_velocity - self.gain * self.compute_error(configuration))
        return self.cost[:, None] * self.compute_jacobian(configuration), self.cost * wanted

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """mink's residual ``(W J, W r, 0)``, with the time step given by :meth:`set_dt`."""
        if self.dt is None:
            raise IntegrationTimestepNotSet(self.__class__.__name__)
        jac, wanted = self.rows(configuration, self.dt)
        return jac, wanted, 0.0

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        """mink's objective ``(H, c)`` of this task (see :meth:`compute_qp_residual`)."""
        jac, wanted, _ = self.compute_qp_residual(configuration)
        return mink.Objective(jac.T @ jac, -wanted @ jac)


class PointTask(RateTask):
    r"""Position of a frame's origin in another frame, on chosen axes.

    .. math:: e = S\,(p(q) - p_d),\quad J = S\,\partial p/\partial q,\quad
              r = \Delta t\, S\,\big(v_d + \lambda\,(p_d - p(q))\big)

    where :math:`p` is the origin of ``frame`` expressed in ``relative_to`` and
    :math:`S` selects ``axes``.

    Parameters
    ----------
    frame
        The frame (link) whose origin is placed.
    relative_to
        The frame the position is measured and expressed in; ``None`` for the world.
    axes
        Which coordinates are controlled: a non-empty subset of ``"xyz"`` in order,
        e.g. ``"xz"``.
    gain
        Feedback gain :math:`\lambda` in 1/s (the report's 20). 0 is pure feedforward.
    cost
        Weight of the task's rows inside its level, one number or one per axis.
    name
        Name used in records; defaults to ``frame`` without a trailing ``_link``.
    """

    def __init__(
        self,
        frame: str,
        relative_to: str | None = None,
        axes: str = "xyz",
        gain: float = 1.0,
        cost: float | Sequence[float] = 1.0,
        name: str | None = None,
    ) -> None:
        if not isinstance(frame, str) or not (relative_to is None or isinstance(relative_to, str)):
            raise TaskDefinitionError(
                f"PointTask: frame and relative_to must be frame names (relative_to may be "
                f"None, the world); got {frame!r} and {relative_to!r}"
            )
        if (
            not isinstance(axes, str)
            or not axes
            or any(a not in _AXES for a in axes)
            or list(axes) != sorted(set(axes), key=_AXES.index)
        ):
            raise TaskDefinitionError(
                f"PointTask({frame!r}): axes must be a non-empty subset of 'xyz' in that "
                f"order (x, y, z, xy, xz, yz or xyz), got {axes!r}"
            )
        self.frame = frame
        self.relative_to = relative_to
        self.axes = axes
        self.name = name or (frame[: -len("_link")] if frame.endswith("_link") else frame)
        self._rows = np.array([_AXES.index(a) for a in axes])
        super().__init__(cost=_check_cost(cost, len(axes), f"PointTask {self.name!r}"))
        self.gain = _check_gain(gain, f"PointTask {self.name!r}")
        self._target_position: np.ndarray | None = None
        self._shape = (len(axes),)
        self._target_velocity = np.zeros(len(axes))
        self.dt: float | None = None
        self._names = _ModelNames()
        self._jacp = self._jacp_ref = self._jacr_ref = None

    @property
    def dim(self) -> int:
        """Number of rows (controlled axes)."""
        return len(self.axes)

    def set_target(
        self, position: Sequence[float], velocity: Sequence[float] | None = None
    ) -> None:
        """Set the goal :math:`p_d` and its velocity :math:`v_d` (feedforward).

        Both are given either on the task's axes only or as full ``(3,)`` vectors, of
        which the task's axes are taken. ``velocity=None`` means a still target.
        """
        if _float_vector(position) and (
            velocity is None or (_float_vector(velocity) and velocity.size > 0)
        ):
            # The common call, from float vectors: one compiled pass. Anything else, or
            # a bad value, takes the general path below, which names the problem.
            p, v = np.empty(self.dim), np.empty(self.dim)
            if target_on_axes(position, _STILL if velocity is None else velocity, self._rows, p, v):
                self._target_position, self._target_velocity = p, v
                return
        # Every task's arrays are alike (new, writable, contiguous float64): the stack's
        # kernel takes them together.
        p = self._finite_on_axes(position, "target position")
        v = (
            np.zeros(self.dim)
            if velocity is None
            else self._finite_on_axes(velocity, "target velocity")
        )
        self._target_position, self._target_velocity = p, v

    @property
    def target_position(self) -> np.ndarray | None:
        """The goal :math:`p_d` on the task's axes (``None`` until set)."""
        return self._target_position

    @target_position.setter
    def target_position(self, value: Sequence[float]) -> None:
        self._target_position = self._finite_on_axes(value, "target position")

    @property
    def target_velocity(self) -> np.ndarray:
        """The goal's velocity :math:`v_d` on the task's axes."""
        return self._target_velocity

    @target_velocity.setter
    def target_velocity(self, value: Sequence[float]) -> None:
        self._target_velocity = self._finite_on_axes(value, "target velocity")

    def _finite_on_axes(self, value: Sequence[float], what: str) -> np.ndarray:
        """``value`` on the task's axes, refused unless finite and within ±1e150 (the
        compiled path's bound: far beyond any position, and squares stay finite)."""
        array = self._on_axes(value, what)
        if not np.all(np.abs(array) <= TARGET_BOUND):
            raise InvalidInputError(
                f"{self.name}: {what} must be finite (and within ±1e150), got {array}"
            )
        return array

    def on_axes(self, vector: Sequence[float]) -> np.ndarray:
        """The task's axes of a full ``(3,)`` vector (a position or a velocity)."""
        return np.asarray(vector, dtype=float)[self._rows]

    def _on_axes(self, value: Sequence[float], what: str) -> np.ndarray:
        """A new array of ``value`` on the task's axes (given on them or as a 3-vector)."""
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{self.name}: {what} must be numbers, got {value!r}") from None
        if array.shape == self._shape:
            return array
        if array.shape == (3,):
            return array[self._rows]
        raise InvalidInputError(
            f"{self.name}: {what} must have {self.dim} values (axes {self.axes!r}) or 3, "
            f"got shape {array.shape}"
        )

    # -- kinematics ------------------------------------------------------------------

    def _ids(self, model: mujoco.MjModel) -> tuple[int, int]:
        body = self._names.resolve(model, "frame", self.frame)
        ref = (
            0 if self.relative_to is None else self._names.resolve(model, "frame", self.relative_to)
        )
        if self._jacp is None or self._jacp.shape[1] != model.nv:
            self._jacp = np.zeros((3, model.nv))
            self._jacp_ref = np.zeros((3, model.nv))
            self._jacr_ref = np.zeros((3, model.nv))
        return body, ref

    def position(self, configuration: mink.Configuration) -> np.ndarray:
        """Full ``(3,)`` position of the frame in ``relative_to`` at the configuration."""
        body, ref = self._ids(configuration.model)
        data = configuration.data
        return data.xmat[ref].reshape(3, 3).T @ (data.xpos[body] - data.xpos[ref])

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        r"""Task error :math:`e = S\,(p(q) - p_d)` on the task's axes."""
        if self.target_position is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        return self.position(configuration)[self._rows] - self.target_position

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        r"""Task Jacobian :math:`S\,\partial p/\partial q`, shape ``(len(axes), nv)``."""
        body, ref = self._ids(configuration.model)
        model, data = configuration.model, configuration.data
        mujoco.mj_jacBody(model, data, self._jacp, None, body)
        if ref == 0:
            return self._jacp[self._rows].copy()
        mujoco.mj_jacBody(model, data, self._jacp_ref, self._jacr_ref, ref)
        jac = relative_jacobian(
            data.xpos[body],
            self._jacp,
            data.xpos[ref],
            data.xmat[ref].reshape(3, 3),
            self._jacp_ref,
            self._jacr_ref,
        )
        return jac[self._rows]

    def rows(self, configuration: mink.Configuration, dt: float) -> tuple[np.ndarray, np.ndarray]:
        r"""Cost-weighted rows and wanted change, :math:`(WJ,\ W r)`, for a step of ``dt``."""
        if self.target_position is None:
            raise TaskDefinitionError(f"PointTask {self.name!r}: set_target() was never called")
        return super().rows(configuration, dt)

    def __repr__(self) -> str:
        return (
            f"PointTask({self.frame!r}, relative_to={self.relative_to!r}, axes={self.axes!r}, "
            f"gain={self.gain}, name={self.name!r})"
        )


class PostureTask(RateTask):
    r"""Drive named joints toward values.

    .. math:: e = q_S - q_d,\quad J = S,\quad
              r = \Delta t\,\big(\dot q_d - \lambda\,(q_S - q_d)\big)

    where :math:`S` selects the named joints. The report's elbow-down posture is every
    foot joint toward :math:`-\pi/2`.

    Parameters
    ----------
    targets
        ``{joint name: target value}``.
    gain
        Gain :math:`\lambda` in 1/s (the report's λs = 10).
    cost
        Weight of the rows inside the level, one number or one per joint.
    name
        Name used in records.
    """

    def __init__(
        self,
        targets: Mapping[str, float],
        gain: float = 1.0,
        cost: float | Sequence[float] = 1.0,
        name: str = "posture",
    ) -> None:
        if not isinstance(targets, Mapping) or not targets:
            raise TaskDefinitionError(
                f"PostureTask {name!r}: targets must be a non-empty {{joint: value}} mapping"
            )
        self.name = name
        self.joints = list(targets)
        super().__init__(cost=_check_cost(cost, len(self.joints), f"PostureTask {name!r}"))
        self.gain = _check_gain(gain, f"PostureTask {name!r}")
        self.target = list(targets.values())
        self._target_velocity = np.zeros(len(self.joints))
        self.dt: float | None = None
        self._names = _ModelNames()
        self._dofs: np.ndarray | None = None

    @property
    def dim(self) -> int:
        """Number of rows (named joints)."""
        return len(self.joints)

    def set_target(
        self, values: Mapping[str, float] | Sequence[float], velocity: Sequence[float] | None = None
    ) -> None:
        """New target values, as ``{joint: value}`` for some joints or one per joint."""
        if isinstance(values, Mapping):
            unknown = [j for j in values if j not in self.joints]
            if unknown:
                raise UnknownNameError("joint of this posture", unknown[0], self.joints)
            target = self.target.copy()
            for joint, value in values.items():
                target[self.joints.index(joint)] = as_number(value, f"{self.name}: {joint}")
            values = target
        self.target = values
        self.target_velocity = np.zeros(self.dim) if velocity is None else velocity

    @property
    def target(self) -> np.ndarray:
        """The target values :math:`q_d`, one per joint."""
        return self._target

    @target.setter
    def target(self, values: Sequence[float]) -> None:
        self._target = _finite_vector(values, self.dim, f"{self.name}: targets")

    @property
    def target_velocity(self) -> np.ndarray:
        r"""The targets' velocities :math:`\dot q_d`, one per joint."""
        return self._target_velocity

    @target_velocity.setter
    def target_velocity(self, values: Sequence[float]) -> None:
        self._target_velocity = _finite_vector(values, self.dim, f"{self.name}: target velocity")

    def dofs(self, model: mujoco.MjModel) -> np.ndarray:
        """Indices in ``q`` of the named joints."""
        if self._dofs is None or self._names._model is not model:
            self._dofs = np.array([self._names.resolve(model, "joint", j) for j in self.joints])
        return self._dofs

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        r"""Task error :math:`e = q_S - q_d`."""
        return configuration.data.qpos[self.dofs(configuration.model)] - self.target

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """Selection matrix of the named joints, shape ``(len(joints), nv)``."""
        jac = np.zeros((self.dim, configuration.model.nv))
        jac[np.arange(self.dim), self.dofs(configuration.model)] = 1.0
        return jac

    def __repr__(self) -> str:
        return f"PostureTask({dict(zip(self.joints, self.target))}, gain={self.gain})"


def task_rows(
    task: mink.Task, configuration: mink.Configuration, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Rows and wanted change :math:`(J, r)` of any task for a step of ``dt``.

    chester_qp's tasks give their own; a plain :class:`mink.Task` gives
    :math:`(\mathrm{cost}\odot J,\ -\mathrm{cost}\odot \alpha e)`, mink's convention.
    """
    rows = getattr(task, "rows", None)
    if rows is not None:
        return rows(configuration, dt)
    jac, wanted, _ = task._weighted_residual(
        task.compute_error(configuration), task.compute_jacobian(configuration)
    )
    return jac, wanted


def task_name(task: object, index: int) -> str:
    """A task's name for records: its ``name`` attribute, else class and position."""
    return getattr(task, "name", None) or f"{type(task).__name__}_{index}"


def validate_task(task: object, robot: Robot) -> None:
    """Check a task's frames and joints against a robot (raises ``ChesterError``)."""
    if isinstance(task, PointTask):
        robot.body_id(task.frame)
        if task.relative_to is not None:
            robot.body_id(task.relative_to)
    elif isinstance(task, PostureTask):
        for joint in task.joints:
            robot.joint_index(joint)
    elif not isinstance(task, mink.Task):
        raise TaskDefinitionError(
            f"{task!r} is not a task: use cq.PointTask, cq.PostureTask or any mink.Task "
            "(tasks that only give a Hessian, mink.BaseTask, cannot be prioritised)"
        )
