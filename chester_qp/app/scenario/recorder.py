"""The record of a scenario's run, filled step by step into a :class:`~chester_qp.Rollout`.

A step's record takes what the step already computed (its :class:`~chester_qp.StepInfo`)
and the world poses of the bodies the point tasks need at the step's end. Those poses
are the ones the controller's next step computes at the start of its own kinematics
(same model, same ``qpos``: the same numbers), so a step's poses are taken from the
controller's data once the next step has run; only where that data holds another
configuration (``dls`` evaluates after moving the prescribed joints, the run's last
step) does the recorder run ``mj_kinematics`` itself, a batch of rows at a time
(:class:`~.row_poses.RowPoses`, which also keeps the collision shapes' poses of the
rows the clearance measures, so that the clearance does not pose them again). What
can be computed for many steps at once is left to batches of
:data:`BATCH` steps: the condition numbers of the toe Jacobians (one
:func:`~chester_qp.control.linalg.condition_numbers` for all, which gives each matrix
the number it gives alone), and the tasks' errors (the products of
:meth:`~chester_qp.PointTask.position` stacked, element for element the same). After
the run come the rates ``qdot`` and the joint-limit excess (element-wise, so the same
numbers as step by step).

The tasks' residuals, reach and condition numbers come from each step's rows, change
and wanted change (:attr:`~chester_qp.StepInfo.rows`), copied as the step ends and
turned into figures :data:`BATCH` steps at a time
(:class:`~.row_figures.RowFigures`): the same numbers as a step's
:attr:`~chester_qp.StepInfo.task_residuals` and :attr:`~chester_qp.StepInfo.condition`,
which a step without rows (a held step) still gives. Where nothing needs a step's end
at once (a ``dls`` run whose rows the recorder poses itself, with its goals computed
ahead), a step's :class:`~chester_qp.StepInfo` is kept whole and all of that is done
a batch at a time. The goals' positions may be given
for the whole run at once (``goals``: what :meth:`Scenario.run` computed for the
targets), else they are asked for step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import mink
import mujoco
import numpy as np

from ...control.linalg import condition_numbers
from ...model.frames import FramePoint
from ..rollout import Rollout
from .row_figures import RowFigures
from .row_poses import RowPoses
from .task_specs import PointSpec, PostureSpec

if TYPE_CHECKING:
    from ...control.controller import Controller
    from ...control.records import StepInfo
    from .scenario import Scenario

__all__ = ["BATCH", "Recorder", "bytes_per_step"]

#: Steps whose condition numbers are computed together.
BATCH = 512


def bytes_per_step(scenario: Scenario) -> float:
    """The memory a run's record takes per step (bytes): the arrays
    :class:`Recorder` allocates and the clearance its :meth:`~Recorder.finish` measures,
    per step."""
    n, tasks = scenario.robot.nq, len(scenario.task_specs)
    points = sum(1 for s in scenario.task_specs if s.kind == "point")
    # t, step_time, coupling_error, limit_excess; q and qdot; infeasible; per task
    # its error and residual and whether it was out of reach; per point task its
    # condition number.
    width: float = 8 * 4 + 8 * 2 * n + 1 + tasks * (8 + 8 + 1) + points * 8
    if scenario.clearance_checker is not None:
        every = int(scenario.summary_settings.get("clearance_every", 5))
        # the steps measured, their distances, the configurations measured and
        # their collision shapes' poses
        shapes = 12 * scenario.robot.mj_model.ngeom
        width += 8 * (1 + len(scenario.clearance_checker.keys) + n + shapes) / max(1, every)
    return width


class Recorder:
    """Fills a :class:`~chester_qp.Rollout` step by step.

    Parameters
    ----------
    scenario
        The scenario being run.
    controller
        The controller running it.
    steps
        How many steps the run has.
    goals
        ``{point task: (steps + 1, 3) positions}`` of goals at the times ``k·dt``
        (k = 0 … steps), for the tasks whose goal the run has computed ahead; the
        others' goals are asked for at each step's end.
    clearance
        Whether :meth:`finish` will measure the clearance (the shapes' poses of the
        rows it measures are then kept as the rows are posed).
    """

    def __init__(
        self,
        scenario: Scenario,
        controller: Controller,
        steps: int,
        goals: dict[str, np.ndarray] | None = None,
        clearance: bool = True,
    ) -> None:
        self.scenario, self.controller, self.steps = scenario, controller, steps
        robot = scenario.robot
        n = robot.nq
        self.t = np.zeros(steps)
        self.q = np.zeros((steps, n))
        self.qdot = np.zeros((steps, n))
        self.step_time = np.zeros(steps)
        self.coupling_error = np.zeros(steps)
        self.limit_excess = np.zeros(steps)
        self.infeasible = np.zeros(steps, dtype=bool)
        names = scenario.task_names
        self.task_error = {name: np.zeros(steps) for name in names}
        self.task_residual = {name: np.zeros(steps) for name in names}
        self.out_of_reach = {name: np.zeros(steps, dtype=bool) for name in names}
        # Condition numbers are those of point tasks' Jacobians.
        self.points = [s.name for s in scenario.task_specs if s.kind == "point"]
        self.condition = {name: np.zeros(steps) for name in self.points}
        self.q_start = scenario.q_start.copy()
        model = robot.mj_model
        self.model = model
        # Point tasks' errors in batches: the bodies their frames and references are
        # on, whose world poses each step keeps, and the goal at each step's end.
        # (Tasks that only bound their value are measured step by step, below.)
        tracking = [s for s in scenario.task_specs if getattr(s.task, "tracks", True)]
        self.point_specs = [s for s in tracking if isinstance(s, PointSpec)]
        self.posture_specs = [s for s in tracking if isinstance(s, PostureSpec)]
        frames = [spec.task.frame_points(model) for spec in self.point_specs]
        self.bodies = sorted({f.body for pair in frames for f in pair})
        self.frames = frames
        size = min(BATCH, steps)
        # The rows' poses (no point task: no body pose to keep); rows whose poses the
        # controller's data did not hold are posed by the recorder's own kinematics,
        # in flush.
        checker = scenario.clearance_checker if clearance else None
        every = int(scenario.summary_settings.get("clearance_every", 5))
        self.row_poses = RowPoses(
            model, size, bool(self.point_specs), steps, None if checker is None else every
        )
        self.data = self.row_poses.data
        self.goals = np.zeros((size, len(self.point_specs), 3))
        # Tasks of other kinds are measured step by step on a mink configuration.
        batched = {id(s) for s in (*self.point_specs, *self.posture_specs)}
        self.other_specs = [s for s in scenario.task_specs if id(s) not in batched]
        self.configuration = mink.Configuration(model) if self.other_specs else None
        self.batch_start = 0  # the first row whose errors are still to compute
        # Condition numbers still to compute: (row, task) and its matrix.
        self.pending: list[tuple[int, str]] = []
        self.blocks: list[np.ndarray] = []
        # The row whose poses wait for the controller's next kinematics (-1: none).
        self.waiting = -1
        # dls evaluates its kinematics after moving the prescribed joints: its data
        # never holds the configuration a row ended on (unless nothing is
        # prescribed), so every row is posed by the recorder's own kinematics, in
        # flush, with no look at the controller's data at each step.
        self.poses_of_controller = controller.mode != "dls" or not scenario.prescribed_joints
        if not self.poses_of_controller:
            self.row_poses.own[:] = bool(self.point_specs)
        self.controller_data = controller.configuration.data
        ahead = goals or {}
        # Goals computed ahead (whole-run arrays) and those asked for step by step.
        self.goals_ahead = [ahead.get(spec.name) for spec in self.point_specs]
        self.goals_of = [
            (j, spec.goal_at)
            for j, (spec, given) in enumerate(zip(self.point_specs, self.goals_ahead))
            if given is None
        ]
        # Where nothing needs a step's end at once (its poses are the recorder's own,
        # its goals computed ahead, no task measured on a configuration), a step's
        # info is kept whole and its figures taken a batch at a time, in flush (a dls
        # step's are in arrays of its own, a held step's are fixed).
        deferred = not self.poses_of_controller and not self.goals_of
        self.kept: list[tuple[float, np.ndarray, StepInfo, float]] | None = None
        if deferred and not self.other_specs:
            self.kept = []
        # Steps' rows waiting for their figures.
        self.row_figures = RowFigures(self.task_residual, self.out_of_reach, self.condition, size)
        # Per task: its name and the rows of its residual and reach.
        self.task_rows = [
            (name, self.task_residual[name], self.out_of_reach[name]) for name in names
        ]
        self.condition_rows = [self.condition[name] for name in self.points]

    def record(
        self, i: int, t: float, q: np.ndarray, q_next: np.ndarray, info: StepInfo, elapsed: float
    ) -> None:
        """Record step ``i``, which went from ``q`` to ``q_next`` and ended at ``t``.

        Rows are recorded in order, from 0.

        Parameters
        ----------
        i, t
            The step's row and the time at its end.
        q, q_next
            The configurations before and after it.
        info
            What the controller said of it.
        elapsed
            Seconds the controller took.
        """
        if self.kept is not None:  # the whole row kept, recorded once its batch is full
            kept = self.kept
            kept.append((t, q_next, info, elapsed))  # q_next: a new array, left alone
            if len(kept) == len(self.row_poses.own):
                self.flush(i + 1)
            return
        self.t[i] = t
        self.q[i] = q_next
        self.step_time[i] = elapsed
        # The previous row's poses: the controller has just evaluated its kinematics
        # at the configuration that row ended on, if it started this step there.
        if self.waiting >= 0:
            self.poses(self.waiting, self.controller_data)
        # This row's goals at t now (the goals remember their last time), its poses
        # once the next step has run, or by the recorder's own kinematics.
        k = i - self.batch_start
        for j, goal_at in self.goals_of:
            self.goals[k, j] = goal_at(t)[0]
        if self.poses_of_controller:
            self.waiting = i
        elif k + 1 == len(self.row_poses.own):
            self.flush(i + 1)
        if self.configuration is not None:
            self.configuration.update(q_next)
            for other in self.other_specs:
                error = other.error(self.configuration, t)
                self.task_error[other.name][i] = float(np.linalg.norm(error))
        self.figures(i, info)

    def kept_figures(self, end: int) -> None:
        """Record the rows kept whole, those before ``end``: their times,
        configurations and step times, then :meth:`figures` (steps whose rows lie in
        arrays of their own laid out alike, a dls run's, handed over together)."""
        rows, start = self.kept or [], end - len(self.kept or [])
        self.t[start:end] = [row[0] for row in rows]
        self.q[start:end] = [row[1] for row in rows]
        self.step_time[start:end] = [row[3] for row in rows]
        kept = [row[2] for row in rows]
        details: list[Any] = [info.details for info in kept]
        packing = getattr(details[0], "packing", None) if details else None
        if packing is not None and all(getattr(d, "packing", None) is packing for d in details):
            self.infeasible[start:end] = [info.infeasible is not None for info in kept]
            outs, scales = [d.out for d in details], [d.dt for d in details]
            self.row_figures.keep_packed_rows(range(start, end), outs, packing, scales)
        else:
            for i, info in enumerate(kept, start=start):
                self.figures(i, info)
        rows.clear()

    def figures(self, i: int, info: StepInfo) -> None:
        """Keep what row ``i``'s figures are made of from its step's ``info``: its
        rows, or else its figures themselves."""
        self.infeasible[i] = info.infeasible is not None
        details: Any = info.details  # a dls record's: its array, where its rows lie
        packing = getattr(details, "packing", None)
        if packing is not None:  # the step's rows in one array of its own: kept whole
            self.row_figures.keep_packed(i, details.out, packing, details.dt)
            return
        step_rows = info.rows
        if step_rows is not None:
            self.row_figures.keep(i, step_rows)
            return
        residuals, out_of_reach = info.task_residuals, info.out_of_reach
        for name, residual, reach in self.task_rows:
            residual[i] = residuals.get(name, 0.0)
            reach[i] = name in out_of_reach
        blocks = info.condition_blocks
        if blocks is None:  # a held step's record has none to compute
            condition = info.condition
            for name, rows in zip(self.points, self.condition_rows):
                rows[i] = condition.get(name, np.nan)
        else:
            for rows in self.condition_rows:
                rows[i] = np.nan
            for name, block in zip(*blocks):
                if name in self.condition:
                    self.pending.append((i, name))
                    self.blocks.append(block)

    def poses(self, i: int, data: mujoco.MjData) -> None:
        """Keep the world poses of row ``i`` from ``data`` when it holds the
        kinematics of the configuration row ``i`` ended on, else leave them to the
        recorder's own kinematics (:class:`~.row_poses.RowPoses`); a full batch's
        errors are then computed."""
        k = i - self.batch_start
        self.row_poses.take(k, i, data, self.q[i])
        self.waiting = -1
        if k + 1 == len(self.row_poses.own):
            self.flush(i + 1)

    def flush(self, end: int) -> None:
        """Compute what is pending of the rows before ``end``: the condition numbers
        and the tasks' errors."""
        if self.kept:  # the figures of the steps kept whole, first
            self.kept_figures(end)
        if self.pending:
            for (i, name), value in zip(self.pending, condition_numbers(self.blocks)):
                self.condition[name][i] = value
            self.pending, self.blocks = [], []
        start, count = self.batch_start, end - self.batch_start
        if count <= 0:
            return
        rows = slice(start, end)
        self.row_poses.pose_own(start, count, self.q)
        positions = _positions(self.row_poses.xpos, self.row_poses.xmat, self.frames, count)
        for j, (spec, position) in enumerate(zip(self.point_specs, positions)):
            axes = spec.task.axis_indices
            ahead = self.goals_ahead[j]
            # Row i ends at t = (i + 1)·dt: the goal's position at that time.
            goal = self.goals[:count, j] if ahead is None else ahead[start + 1 : end + 1]
            error = position[:, axes] - goal[:, axes]
            self.task_error[spec.name][rows] = _norms(error)
        for posture in self.posture_specs:
            dofs = posture.task.dofs(self.model)
            offsets = self.q[rows][:, dofs] - posture.task.target
            self.task_error[posture.name][rows] = _norms(offsets)
        self.batch_start = end

    def finish(self, clearance: bool) -> Rollout:
        """The :class:`~chester_qp.Rollout` of the steps recorded.

        Parameters
        ----------
        clearance
            Also measure the smallest distances between the legs and to the board,
            every ``clearance_every`` steps (when the scenario names the legs).
        """
        scenario, controller = self.scenario, self.controller
        if self.waiting >= 0:  # the last row: no step came after it
            self.poses(self.waiting, self.data)
        self.flush(self.steps)
        self.row_figures.compute()
        robot, q = scenario.robot, self.q
        self.qdot[:] = np.diff(q, axis=0, prepend=self.q_start[None, :]) / scenario.dt
        excess = np.maximum(np.max(robot.lower - q, axis=1), np.max(q - robot.upper, axis=1))
        self.limit_excess[:] = np.maximum(excess, 0.0)
        if scenario.couplings:
            self.coupling_error[:] = np.max(np.abs(_coupling_errors(controller, q)), axis=1)
        rollout = Rollout(
            scenario=scenario.name,
            mode=controller.mode,
            solver=controller.solver if controller.mode != "dls" else "dls",
            dt=scenario.dt,
            joint_names=list(scenario.robot.joint_names),
            t=self.t,
            q=self.q,
            qdot=self.qdot,
            task_error=self.task_error,
            task_residual=self.task_residual,
            out_of_reach=self.out_of_reach,
            condition=self.condition,
            step_time=self.step_time,
            coupling_error=self.coupling_error,
            limit_excess=self.limit_excess,
            infeasible=self.infeasible,
            summary_settings=dict(scenario.summary_settings),
        )
        if clearance and scenario.clearance_checker is not None:
            every = int(scenario.summary_settings.get("clearance_every", 5))
            steps = np.arange(0, self.steps, max(1, every))
            rollout.clearance_steps = steps
            # The shapes' poses of the rows posed already, and the recorder's own
            # data for the others (its kinematics are done with).
            posed = self.row_poses.shapes() if self.row_poses.every else None
            rollout.clearance = scenario.clearance_checker.over(
                self.q[steps], self.data, posed=posed
            )
        self.row_poses.release()
        return rollout


def _coupling_errors(controller: Controller, q: np.ndarray) -> np.ndarray:
    """``(rows, couplings)``: :meth:`~chester_qp.Controller.coupling_errors` of every
    row of ``q``; for a robot whose ``q`` is its dofs' values, one matrix-vector
    product per row with the couplings' matrix (the same products as the
    controller's), else row by row."""
    reduction = controller.reduction
    if not reduction.dofs.identity:
        return np.array([controller.coupling_errors(row) for row in q])
    couplings = reduction.couplings
    return np.matmul(couplings.C, q[..., None])[..., 0] - couplings.value


def _positions(
    xpos: np.ndarray, xmat: np.ndarray, frames: list[tuple[FramePoint, FramePoint]], count: int
) -> list[np.ndarray]:
    """Per ``(frame, reference)`` of ``frames``, the ``(count, 3)`` positions of the
    frame in its reference at the first ``count`` of a batch's body poses: the same
    products, element for element, as :meth:`~chester_qp.PointTask.position`'s."""
    # Tasks measured from one frame (the skate's toes, all relative to one body)
    # share its poses: the same products once (a frame is known by its numbers,
    # signs of zeros included).
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    positions = []
    for frame, ref in frames:
        x = _world_origin(xpos, xmat, frame, count)  # its axes are not needed
        known = poses.get(repr(ref))
        if known is None:
            known = poses[repr(ref)] = _world_pose(xpos, xmat, ref, count)
        x_ref, R_ref = known
        positions.append(np.matvec(R_ref.transpose(0, 2, 1), x - x_ref))
    return positions


def _world_origin(xpos: np.ndarray, xmat: np.ndarray, frame: FramePoint, count: int) -> np.ndarray:
    """The ``(count, 3)`` world origins of ``frame`` at the first ``count`` of a batch's
    body poses (``xpos``, ``xmat``: MuJoCo's, stacked), as
    :func:`~chester_qp.model.frames.world_pose` gives each."""
    k = frame.body
    R_body = xmat[:count, k].reshape(count, 3, 3)
    return xpos[:count, k] + np.matmul(R_body, np.asarray(frame.offset))


def _world_pose(
    xpos: np.ndarray, xmat: np.ndarray, frame: FramePoint, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~chester_qp.model.frames.world_pose` of ``frame`` at the first ``count`` of
    a batch's body poses: ``(count, 3)`` origins and ``(count, 3, 3)`` axes."""
    R_body = xmat[:count, frame.body].reshape(count, 3, 3)
    axes = np.matmul(R_body, np.reshape(frame.rotation, (3, 3)))
    return _world_origin(xpos, xmat, frame, count), axes


def _norms(rows: np.ndarray) -> np.ndarray:
    """The norm of every row, as :func:`numpy.linalg.norm` gives each alone: the
    square root of its dot with itself (one matrix product per row, which numpy
    hands to BLAS's dot, as it does one vector's)."""
    rows = np.ascontiguousarray(rows)
    return np.sqrt(np.matmul(rows[:, None, :], rows[:, :, None])[:, 0, 0])
