r"""The point task: the origin of a frame (or a point fixed in it), in another frame,
on chosen axes.

.. math:: e = S\,(p(q) - p_d),\quad J = S\,\partial p/\partial q,\quad
          r = \Delta t\, S\,\big(v_d - \lambda\,(p(q) - p_d)\big)

where :math:`p` is the origin of ``frame`` expressed in ``relative_to`` and :math:`S`
selects ``axes``. A frame is a body or a site of the model. The frame kinematics
(:math:`p` and :math:`\partial p/\partial q`, one column per dof, on every MuJoCo
joint type) come from :class:`~chester_qp.model.frames.FrameRequests`, shared by
every task of a stack; :func:`point_rows` turns them into every point task's rows in
one pass.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from operator import methodcaller
from typing import TypeGuard, TypeVar

import mink
import mujoco
import numpy as np

from ..errors import InvalidInputError, TaskDefinitionError, holds_bool_or_text
from ..jit import kernel
from ..model.frames import FramePoint, FrameRequests, moving_dofs, resolve_frame, world_pose
from ..model.robot import Robot
from .base import Task, TaskRows

__all__ = [
    "FLOAT64",
    "STILL",
    "TARGET_BOUND",
    "AxisRows",
    "PointTargets",
    "PointTask",
    "axes_of",
    "axis_values",
    "compiled_target",
    "float_vector",
    "point_rows",
    "take_samples",
    "target_on_axes",
]

_AXES = "xyz"
# The tasks AxisRows serves: chester_qp tasks with axis_indices, targets and velocities.
AxisTaskT = TypeVar("AxisTaskT", bound=Task)
#: The dtype the setters' compiled paths take (float64; the builtin descriptor, which
#: NumPy's float arrays share, so that a check of it is one identity test).
FLOAT64 = np.dtype(float)
#: The velocity the target kernels take for none given: a still target.
STILL = np.zeros(0)
_NDARRAY = np.ndarray
# Every task's live parameters, read in one pass per stack and step.
_LIVE = methodcaller("live_parameters")
TARGET_BOUND = 1e150  # far above any position; squares of the values stay finite


@kernel
def point_rows(positions, jacobians, rows, parameters, weighted, dt, A, r, E):
    r"""The stack's rows of point tasks: for every row :math:`m` of task :math:`k` on
    axis :math:`a` of frame :math:`f`,

    .. math:: e_m = p_{f,a} - p_d,\quad A_m = c\,J_{f,a},\quad
              r_m = c\,\Delta t\,\big(v_d - \lambda\, e_m\big)

    with :math:`c, \lambda, p_d, v_d` the task's cost (1 unless ``weighted``), gain,
    target and its velocity on that axis.

    Parameters
    ----------
    positions, jacobians
        The frames' positions ``(n, 3)`` and Jacobians ``(n, 3, nv)``.
    rows
        ``(R, 5)`` ints: task index ``k``, axis ``a``, the axis's index within the
        task, the row of the stack, the frame index ``f``.
    parameters
        Tuple of every task's ``(p_d, v_d, c, λ)``, the first three one value per
        axis (:meth:`~chester_qp.tasks.Task.live_parameters`).
    weighted
        Whether the rows are weighted by the costs.
    dt
        The step.
    A, r, E
        The stack's rows, wanted changes and errors, written on the rows named.
    """
    nv = A.shape[1]
    for m in range(rows.shape[0]):
        k, a, local, row, f = rows[m, 0], rows[m, 1], rows[m, 2], rows[m, 3], rows[m, 4]
        target, velocity, cost, gain = parameters[k]
        c = cost[local] if weighted else 1.0
        error = positions[f, a] - target[local]
        E[row] = error
        r[row] = c * dt * (velocity[local] - gain * error)
        for col in range(nv):
            A[row, col] = c * jacobians[f, a, col]


@kernel
def _take_axes(value, rows, out):
    """``out = value`` (given on the axes) or ``value[rows]`` (a 3-vector); whether the
    size fitted and every value is finite and within ±1e150."""
    if value.size == rows.size:
        for i in range(rows.size):
            out[i] = value[i]
    elif value.size == 3:
        for i in range(rows.size):
            out[i] = value[rows[i]]
    else:
        return False
    for i in range(rows.size):
        if not abs(out[i]) <= TARGET_BOUND:  # NaN fails too
            return False
    return True


@kernel
def target_on_axes(position, velocity, rows, p, v):
    r"""A point task's target and its velocity on its axes ``rows``: each given on the
    axes or as a 3-vector (``velocity`` of size 0: a still target, :math:`v = 0`).
    Returns ``False`` when a size does not fit or a value is not finite (or beyond
    ±1e150); ``p`` and ``v`` are then undefined."""
    if not _take_axes(position, rows, p):
        return False
    if velocity.size == 0:
        v[:] = 0.0
        return True
    return _take_axes(velocity, rows, v)


def float_vector(value: object) -> TypeGuard[np.ndarray]:
    """Whether ``value`` is a 1-D float64 NumPy array (what the compiled paths take)."""
    return type(value) is _NDARRAY and value.dtype is FLOAT64 and value.ndim == 1


def compiled_target(
    position: object, velocity: object, axis_indices: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """A point's target and its velocity on ``axis_indices`` as new arrays, from float
    vectors in one compiled pass (:func:`target_on_axes`); ``None`` for anything else
    (other types, an empty velocity) or a value the setters' general path must name."""
    if not float_vector(position):
        return None
    if velocity is None:
        velocity = STILL
    elif not (float_vector(velocity) and velocity.size):
        return None
    n = axis_indices.size
    p, v = np.empty(n), np.empty(n)
    if not target_on_axes(position, velocity, axis_indices, p, v):
        return None
    return p, v


def axes_of(axes: object, what: str, allow_empty: bool = False) -> np.ndarray:
    """The indices of an axis string (a subset of ``"xyz"`` in that order), or a
    :class:`~chester_qp.errors.TaskDefinitionError` that starts with ``what``."""
    if (
        not isinstance(axes, str)
        or (not axes and not allow_empty)
        or any(a not in _AXES for a in axes)
        or list(axes) != sorted(set(axes), key=_AXES.index)
    ):
        empty = "" if allow_empty else "non-empty "
        raise TaskDefinitionError(
            f"{what} must be a {empty}subset of 'xyz' in that order (x, y, z, xy, xz, yz "
            f"or xyz{', or empty for none' if allow_empty else ''}), got {axes!r}"
        )
    return np.array([_AXES.index(a) for a in axes], dtype=np.int64)


def axis_values(
    value: Sequence[float] | np.ndarray, axis_indices: np.ndarray, axes: str, what: str
) -> np.ndarray:
    """A new array of ``value`` on the axes ``axis_indices`` (given on them or as a
    3-vector), refused unless finite and within ±1e150 (the compiled path's bound:
    far beyond any position, and squares stay finite). ``what`` starts the message
    (the task's name and the input)."""
    if holds_bool_or_text(value):
        raise InvalidInputError(f"{what} must be numbers, not bools or text; got {value!r}")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be numbers, got {value!r}") from None
    if array.shape == (3,):
        array = array[axis_indices]
    elif array.shape != (axis_indices.size,):
        raise InvalidInputError(
            f"{what} must have {axis_indices.size} values (axes {axes!r}) or 3, "
            f"got shape {array.shape}"
        )
    if not np.all(np.abs(array) <= TARGET_BOUND):
        raise InvalidInputError(f"{what} must be finite (and within ±1e150), got {array}")
    return array


class PointTask(Task):
    r"""Position of a frame's origin (or of a point fixed in the frame) in another
    frame, on chosen axes.

    .. math:: e = S\,(p(q) - p_d),\quad J = S\,\partial p/\partial q,\quad
              r = \Delta t\, S\,\big(v_d + \lambda\,(p_d - p(q))\big)

    where :math:`p` is the origin of ``frame`` expressed in ``relative_to`` and
    :math:`S` selects ``axes``. :math:`J` has a column per dof (``nv``): on ball and
    free joints, the velocities MuJoCo integrates.

    Parameters
    ----------
    frame
        The frame whose origin is placed: a body (a link) or a site of the model (a
        body's name is taken first).
    relative_to
        The frame (body or site) the position is measured and expressed in; ``None``
        for the world.
    axes
        Which coordinates are controlled: a non-empty subset of ``"xyz"`` in order,
        e.g. ``"xz"``.
    gain
        Feedback gain :math:`\lambda` in 1/s (the report's 20). 0 is pure feedforward.
    cost
        Weight of the task's rows inside its level, one number or one per axis.
    name
        Name used in records; defaults to ``frame`` without a trailing ``_link``.
    offset
        A point fixed in ``frame``, in its axes, to place instead of its origin
        (``None``: the origin).
    lower, upper
        Bounds on the position on every axis (one number or one per axis; ``None``
        for none): the task keeps :math:`l \le S p \le h` at its level (see
        :meth:`~chester_qp.tasks.Task.set_bounds`), e.g. ``axes="z", lower=0.0``.
    track
        Whether the task also tracks a target (default: only without bounds).
    """

    dls_role = "chain"
    reports_condition = True

    def __init__(
        self,
        frame: str,
        relative_to: str | None = None,
        axes: str = "xyz",
        gain: float = 1.0,
        cost: float | Sequence[float] | np.ndarray = 1.0,
        name: str | None = None,
        offset: Sequence[float] | np.ndarray | None = None,
        lower: float | Sequence[float] | np.ndarray | None = None,
        upper: float | Sequence[float] | np.ndarray | None = None,
        track: bool | None = None,
    ) -> None:
        if not isinstance(frame, str) or not (relative_to is None or isinstance(relative_to, str)):
            raise TaskDefinitionError(
                f"PointTask: frame and relative_to must be frame names (relative_to may be "
                f"None, the world); got {frame!r} and {relative_to!r}"
            )
        self.axis_indices = axes_of(axes, f"PointTask({frame!r}): axes")
        self.frame = frame
        self.relative_to = relative_to
        self.axes = axes
        self.offset = None if offset is None else self._checked_offset(frame, offset)
        default = frame[: -len("_link")] if frame.endswith("_link") else frame
        super().__init__(name or default, len(axes), gain, cost)
        self._target_position: np.ndarray | None = None
        self._shape = (len(axes),)
        self._target_velocity = np.zeros(len(axes))
        # Every new target is kept as the rows read it (live_parameters): one tuple per
        # task and step for the stack's kernel.
        self.keep_live_target(np.zeros(len(axes)), self._target_velocity)
        self._frames: tuple[mujoco.MjModel, FramePoint, FramePoint] | None = None
        if lower is not None or upper is not None or track is not None:
            self.set_bounds(lower, upper, track)

    @staticmethod
    def _checked_offset(frame: str, offset: Sequence[float] | np.ndarray) -> np.ndarray:
        try:
            array = np.array(offset, dtype=float)
        except (TypeError, ValueError):
            array = np.zeros(0)
        if array.shape != (3,) or not np.all(np.isfinite(array)):
            raise TaskDefinitionError(
                f"PointTask({frame!r}): offset must be 3 finite numbers (a point in the "
                f"frame's axes), got {offset!r}"
            )
        return array

    # -- targets ---------------------------------------------------------------------

    def set_target(
        self,
        position: Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Set the goal :math:`p_d` and its velocity :math:`v_d` (feedforward).

        Both are given either on the task's axes only or as full ``(3,)`` vectors, of
        which the task's axes are taken. ``velocity=None`` means a still target.
        """
        # The common call, from float vectors: checked and converted in one compiled
        # pass. Anything else, or a bad value, takes the general path below, which
        # names the problem.
        fast = compiled_target(position, velocity, self.axis_indices)
        if fast is not None:
            self._target_position, self._target_velocity = fast
            self.keep_live_target(*fast)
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
        self.keep_live_target(p, v)

    def targets_over(
        self, positions: np.ndarray, velocities: np.ndarray | None = None
    ) -> PointTargets:
        """The task's targets over a run, known ahead (a goal sampled at every step),
        checked once here: :meth:`PointTargets.set` then makes a sample the target at
        each step, as :meth:`set_target` would, without checking it again.

        Parameters
        ----------
        positions, velocities
            ``(samples, 3)`` or ``(samples, len(axes))``, one row per sample;
            ``velocities=None`` for a still target at every sample.

        Raises
        ------
        InvalidInputError
            Tables of another shape, or a value that is not finite (or beyond
            ±1e150), named by its sample.
        """
        return PointTargets(self, positions, velocities, self._take_target)

    def _take_target(self, position: np.ndarray, velocity: np.ndarray) -> None:
        """Make checked arrays on the axes the target (:class:`PointTargets`' way in)."""
        self._target_position, self._target_velocity = position, velocity
        self.keep_live_target(position, velocity)

    @property
    def target_position(self) -> np.ndarray | None:
        """The goal :math:`p_d` on the task's axes (``None`` until set)."""
        return self._target_position

    @target_position.setter
    def target_position(self, value: Sequence[float] | np.ndarray) -> None:
        self._target_position = self._finite_on_axes(value, "target position")
        self.keep_live_target(self._target_position, self._target_velocity)

    @property
    def target_velocity(self) -> np.ndarray:
        """The goal's velocity :math:`v_d` on the task's axes."""
        return self._target_velocity

    @target_velocity.setter
    def target_velocity(self, value: Sequence[float] | np.ndarray) -> None:
        self._target_velocity = self._finite_on_axes(value, "target velocity")
        self.keep_live_target(self.value_offset(), self._target_velocity)

    def missing_target(self) -> str | None:
        """Why the task cannot be evaluated yet, or ``None`` (a task that only bounds
        its position needs no target)."""
        if self._target_position is None and self.tracks:
            return "set_target() was never called"
        return None

    def value_offset(self) -> np.ndarray:
        """The target on the task's axes (zeros without one): the bounds are on the
        position itself."""
        return np.zeros(self.dim) if self._target_position is None else self._target_position

    def on_axes(self, vector: Sequence[float] | np.ndarray) -> np.ndarray:
        """The task's axes of a full ``(3,)`` vector (a position or a velocity)."""
        return np.asarray(vector, dtype=float)[self.axis_indices]

    def _finite_on_axes(self, value: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
        """``value`` on the task's axes, refused unless finite and within ±1e150 (the
        compiled path's bound: far beyond any position, and squares stay finite)."""
        return axis_values(value, self.axis_indices, self.axes, f"{self.name}: {what}")

    # -- the model -------------------------------------------------------------------

    def check(self, robot: Robot) -> None:
        """Check that both frames exist on the robot."""
        self.frame_points(robot.mj_model)

    def moving_dofs(self, robot: Robot) -> np.ndarray:
        """The dofs that move ``frame`` relative to ``relative_to``: those on the chain
        of one of the two bodies, not on both."""
        frame, ref = self.frame_points(robot.mj_model)
        return np.array(moving_dofs(robot.mj_model, frame.body, ref.body), dtype=int)

    def point_request(self, model: mujoco.MjModel, frames: FrameRequests) -> int:
        """The task's point in a stack's kinematics (:class:`AxisRows`): its frame in
        its reference, position only."""
        return frames.add(*self.frame_points(model), orientation=False)

    def frame_points(self, model: mujoco.MjModel) -> tuple[FramePoint, FramePoint]:
        """The frame (with its offset) and its reference on ``model`` (the world's
        frame, body 0, for none); an :class:`~chester_qp.errors.UnknownNameError`
        naming the bodies and sites for a name that is neither."""
        if self._frames is None or self._frames[0] is not model:
            frame = resolve_frame(model, self.frame, self.offset)
            ref = (
                FramePoint(0)
                if self.relative_to is None
                else resolve_frame(model, self.relative_to)
            )
            self._frames = (model, frame, ref)
        return self._frames[1], self._frames[2]

    def bodies(self, model: mujoco.MjModel) -> tuple[int, int]:
        """Body ids of the frame and of its reference (0, the world, for none)."""
        frame, ref = self.frame_points(model)
        return frame.body, ref.body

    def position(self, configuration: mink.Configuration) -> np.ndarray:
        """Full ``(3,)`` position of the frame in ``relative_to`` at the configuration."""
        frame, ref = self.frame_points(configuration.model)
        x, _ = world_pose(configuration.data, frame)
        x_ref, R_ref = world_pose(configuration.data, ref)
        return R_ref.T @ (x - x_ref)

    def __repr__(self) -> str:
        offset = "" if self.offset is None else f", offset={self.offset.tolist()}"
        return (
            f"PointTask({self.frame!r}, relative_to={self.relative_to!r}, axes={self.axes!r}, "
            f"gain={self.gain}, name={self.name!r}{offset})"
        )


class AxisRows(TaskRows[AxisTaskT]):
    """Every task of a stack whose rows are a point's position on chosen axes, of
    whatever type (point tasks, the centre of mass, any task whose point is another
    kinematic quantity), evaluated together by one :func:`point_rows` call. Each task
    names its point in the stack's shared kinematics, ``point_request(model, frames)``
    (the index :class:`~chester_qp.model.frames.FrameRequests` gives it)."""

    def __init__(
        self,
        tasks: Sequence[AxisTaskT],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        # Every row: (task, axis, index on the task's axes, row of the stack, frame).
        # Every AxisRows task (PointTask, ComTask) has axis_indices and point_request;
        # Task, the TypeVar's bound, declares neither.
        self.row_map = np.array(
            [
                (k, axis, local, start + local, point)
                for k, (task, start) in enumerate(zip(tasks, self.starts))
                for point in [task.point_request(model, frames)]  # type: ignore[attr-defined]
                for local, axis in enumerate(task.axis_indices)  # type: ignore[attr-defined]
            ],
            dtype=np.int64,
        ).reshape(-1, 5)

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The tasks' rows (see :class:`TaskRows`)."""
        # Targets, gains and costs are read at every step: a user may retune a task
        # live (the setters checked them, and keep them as one tuple per task). A task
        # that only bounds its point may have no target: its errors are then the
        # positions themselves (a value offset of zeros).
        point_rows(
            frames.positions,
            frames.jacobians,
            self.row_map,
            tuple(map(_LIVE, self.tasks)),
            weighted,
            dt,
            A,
            r,
            E,
        )


PointTask.rows_type = AxisRows


class PointTargets:
    """A :class:`PointTask`'s targets at every sample of a run, checked once (made by
    :meth:`PointTask.targets_over`, which gives it ``take``, the task's way of taking a
    checked target): :meth:`set` gives the task the targets of a sample at the cost of
    two copies, for a run that sets them at every step."""

    def __init__(
        self,
        task: PointTask,
        positions: np.ndarray,
        velocities: np.ndarray | None,
        take: Callable[[np.ndarray, np.ndarray], None],
    ) -> None:
        self.task = task
        #: The task's way of taking a checked target (its own setter's last step).
        self.take = take
        self.positions = self._table(positions, "target positions")
        self.samples = self.positions.shape[0]
        if velocities is None:
            self.velocities = np.zeros_like(self.positions)
        else:
            self.velocities = self._table(velocities, "target velocities")
            if self.velocities.shape[0] != self.samples:
                raise InvalidInputError(
                    f"{task.name}: {self.velocities.shape[0]} target velocities for "
                    f"{self.samples} target positions: give one per sample"
                )

    def _table(self, values: np.ndarray, what: str) -> np.ndarray:
        """``values`` on the task's axes, one row per sample, as a new C-ordered array
        (the same checks as :func:`axis_values`, row by row)."""
        task = self.task
        label = f"{task.name}: {what}"
        if holds_bool_or_text(values):
            raise InvalidInputError(f"{label} must be numbers, not bools or text")
        try:
            table = np.array(values, dtype=float, ndmin=2)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{label} must be a table of numbers") from None
        rows = task.axis_indices
        if table.ndim == 2 and table.shape[1] == 3:
            table = np.take(table, rows, axis=1)  # a new C-ordered array
        elif table.ndim != 2 or table.shape[1] != rows.size:
            raise InvalidInputError(
                f"{label} must have {rows.size} columns (axes {task.axes!r}) or 3, one row "
                f"per sample; got shape {table.shape}"
            )
        # The whole table at once (a reduction along its rows is several times
        # slower); the rows only to name the first bad sample.
        within = np.abs(table) <= TARGET_BOUND  # NaN is not
        if within.all():
            return table
        bad = int(np.flatnonzero(~within.all(axis=1))[0])
        raise InvalidInputError(
            f"{label} must be finite (and within ±1e150); sample {bad} is {table[bad]}"
        )

    def set(self, position_sample: int, velocity_sample: int | None = None) -> None:
        """Make sample ``position_sample``'s position (and ``velocity_sample``'s
        velocity, default the same sample) the task's target.

        Raises
        ------
        InvalidInputError
            A sample outside ``0 … samples − 1``.
        """
        velocity_sample = position_sample if velocity_sample is None else velocity_sample
        n = self.samples
        if not (0 <= position_sample < n and 0 <= velocity_sample < n):
            raise _samples_refused([self.task.name], n, position_sample, velocity_sample)
        # New arrays, as set_target gives the task: a caller changing them in place
        # leaves the table alone.
        self.take(self.positions[position_sample].copy(), self.velocities[velocity_sample].copy())

    @staticmethod
    def together(
        targets: Sequence[PointTargets], copies: bool = True
    ) -> Callable[[int, int], None]:
        """One call that does :meth:`set` of every one of ``targets`` for the same
        samples (a run setting all its point tasks' targets at each step): the samples
        are checked once against the shortest table.

        Parameters
        ----------
        targets
            The tables, each of its own task.
        copies
            Give each task copies of the rows, as :meth:`set` does. ``False`` gives
            the rows themselves (views of the tables): for a caller that owns the
            tables and the tasks and changes neither target in place (a run, whose
            tasks and tables are its own), two copies less per task and call.

        Returns
        -------
        callable
            ``set_all(position_sample, velocity_sample)``; it raises
            :class:`~chester_qp.InvalidInputError` for a sample outside
            ``0 … samples − 1`` of the shortest table, before any task is set.
        """
        tables = [(t.take, t.positions, t.velocities) for t in targets]
        n = min((t.samples for t in targets), default=0)
        names = [t.task.name for t in targets]

        def refuse(position_sample: int, velocity_sample: int) -> InvalidInputError:
            return _samples_refused(names, n, position_sample, velocity_sample)

        def set_all(position_sample: int, velocity_sample: int) -> None:
            if not (0 <= position_sample < n and 0 <= velocity_sample < n):
                raise refuse(position_sample, velocity_sample)
            for take, positions, velocities in tables:
                # New arrays, as set gives them.
                take(positions[position_sample].copy(), velocities[velocity_sample].copy())

        def set_rows(position_sample: int, velocity_sample: int) -> None:
            if not (0 <= position_sample < n and 0 <= velocity_sample < n):
                raise refuse(position_sample, velocity_sample)
            for take, positions, velocities in tables:
                take(positions[position_sample], velocities[velocity_sample])

        if not copies:
            return set_rows
        return set_all

    @staticmethod
    def in_place(targets: Sequence[PointTargets]) -> Callable[[int, int], None]:
        """One call that makes the same samples every one of ``targets``' target, as
        :meth:`together` does, by writing them into arrays the tasks hold.

        Each task is given once, here, views of one array of the run as its target
        position and velocity (:meth:`live`: what its setter gives it, taken by its
        own way in); each call then copies one sample's positions of every task and
        one sample's velocities into it: two copies for all the tasks, and no call
        into any task. Every table's rows are joined once, here, into one table of
        positions and one of velocities (the same numbers).

        For a caller that owns the tasks and the tables (a run): a task's target
        changes in place at every call, so nothing may keep an earlier target of one
        of the tasks and expect it to stay; a task given a target otherwise (its
        setter) leaves this behind, and is set by these arrays no longer.

        Parameters
        ----------
        targets
            The tables, each of its own task.

        Returns
        -------
        callable
            ``set_all(position_sample, velocity_sample)``; it raises
            :class:`~chester_qp.InvalidInputError` for a sample outside
            ``0 … samples − 1`` of the shortest table, before any task is set.
        """
        n = min((t.samples for t in targets), default=0)
        names = [t.task.name for t in targets]
        live, positions, velocities = PointTargets.live(targets)
        position, velocity = live[: positions.shape[1]], live[positions.shape[1] :]

        def set_all(position_sample: int, velocity_sample: int) -> None:
            if not take_samples(
                position, positions, position_sample, velocity, velocities, velocity_sample
            ):
                raise _samples_refused(names, n, position_sample, velocity_sample)

        return set_all

    @staticmethod
    def live(targets: Sequence[PointTargets]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Give every one of ``targets``' tasks views of one array of the run as its
        target position and velocity, as :meth:`in_place` does, and join the tables.

        Parameters
        ----------
        targets
            The tables, each of its own task.

        Returns
        -------
        tuple
            ``(live, positions, velocities)``: ``live`` holds every task's target
            position, one after the other, then every task's velocity (what the
            tasks read, ``positions.shape[1] + velocities.shape[1]`` values);
            ``positions`` and ``velocities`` are the tables' rows joined, one row per
            sample, cut to the shortest table. Writing a sample's position row into
            ``live[:positions.shape[1]]`` and a velocity row into the rest makes
            them the tasks' targets (what :meth:`in_place`'s call does), with the
            caveats :meth:`in_place` states.
        """
        n = min((t.samples for t in targets), default=0)
        positions = np.concatenate([t.positions[:n] for t in targets], axis=1)
        velocities = np.concatenate([t.velocities[:n] for t in targets], axis=1)
        # One array for all (positions, then velocities): a caller writing every
        # step's targets at once copies into one array.
        live = np.zeros(positions.shape[1] + velocities.shape[1])
        position, velocity = live[: positions.shape[1]], live[positions.shape[1] :]
        start = 0
        for t in targets:
            stop = start + t.positions.shape[1]
            t.take(position[start:stop], velocity[start:stop])
            start = stop
        return live, positions, velocities


def _samples_refused(
    names: Sequence[str], samples: int, position_sample: int, velocity_sample: int
) -> InvalidInputError:
    """The error for samples outside the ``samples`` rows of the tasks' tables."""
    return InvalidInputError(
        f"{', '.join(names)}: samples {position_sample}, {velocity_sample} of targets "
        f"known at {samples} samples (0 … {samples - 1})"
    )


@kernel
def take_samples(position, positions, position_sample, velocity, velocities, velocity_sample):
    """``position[:] = positions[position_sample]`` and ``velocity[:] =
    velocities[velocity_sample]`` in one compiled call; False, and nothing copied,
    for a sample outside the tables' rows."""
    n = positions.shape[0]
    if not (0 <= position_sample < n and 0 <= velocity_sample < velocities.shape[0]):
        return False
    for i in range(position.size):
        position[i] = positions[position_sample, i]
    for i in range(velocity.size):
        velocity[i] = velocities[velocity_sample, i]
    return True
