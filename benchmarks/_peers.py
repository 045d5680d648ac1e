r"""The skate's weighted problem written with mink's and with pink's own tasks.

chester_qp's ``"weighted"`` mode solves, per step,

.. math:: \min_{\Delta q}\ \tfrac12\sum_i w_i^2\|S_i(J_i\Delta q - r_i)\|^2
          + \tfrac12\varepsilon\|\Delta q\|^2
          \quad\text{s.t. locks, prescriptions, the board coupling, joint limits}

with :math:`r_i = \Delta t\,(v_{d,i} + \lambda\,(p_{d,i} - p_i))` for the toes and
:math:`r = \Delta t\,\lambda_s (q_d - q)` for the elbow-down posture. The peers state
the same problem in their own vocabulary:

- a toe goal is a frame task on the toe body, relative to ``world_yaw_d`` (mink's
  ``RelativeFrameTask``; pink's world ``FrameTask`` with the goal carried into the
  world by the placement of ``world_yaw_d``, which no free joint moves), with
  orientation cost 0 and target rotation equal to the toe's current one (so that
  the SE(3) error is the position error); their task gain is the fraction
  :math:`\alpha = \lambda\Delta t` per step, and the feedforward velocity becomes a
  target shifted by :math:`v_d/\lambda`, since
  :math:`-\alpha\,(p - p_d - v_d/\lambda) = \Delta t\,(v_d + \lambda (p_d - p))`;
- a left toe (goal on x and z only) gets position cost 0 on its local y: its free
  joints (leg and foot) turn about that axis, so it never moves along it; its goal's
  y is put in the plane the toe can move in, so that the goal is reachable exactly
  as on x and z;
- the posture is the library's posture task with cost ``w₁ = 0.01`` on the four foot
  joints and 0 elsewhere, gain :math:`\alpha = \lambda_s\Delta t`;
- locked and prescribed joints are frozen by equality constraints (prescribed
  values are written into ``q`` before the solve), the board coupling is one more
  equality row, the joint limits are the library's configuration limit with gain 1,
  and the damping is chester_qp's :math:`\varepsilon`.

Each peer's :meth:`step` is its whole step: configuration update, target updates,
solve and integration.
"""

from __future__ import annotations

import time

import mink
import numpy as np
import pink
import pinocchio as pin
from pink.tasks import FrameTask, LinearHolonomicTask
from pink.tasks import PostureTask as PinkPostureTask

import chester_qp as cq

try:
    from ._common import SkateReplay
except ImportError:  # run as a script from benchmarks/
    from _common import SkateReplay

__all__ = ["MinkPeer", "PinkPeer", "ProblemSpec"]


class ProblemSpec:
    """What both peers need to know of the skate's weighted problem.

    Parameters
    ----------
    replay
        The recorded skate (its scenario gives tasks, gains and constraints).
    """

    def __init__(self, replay: SkateReplay) -> None:
        sc = replay.scenario
        robot = sc.robot
        ctrl, _ = sc.build_controller(mode="weighted")
        self.replay = replay
        self.robot = robot
        self.dt = sc.dt
        self.damping = float(ctrl.damping[0])
        weights = ctrl.level_weights
        self.toes: list[tuple[str, str, str, float, float]] = []  # name, frame, ref, λ, w
        self.posture_cost = np.zeros(robot.nq)
        self.posture_target = np.zeros(robot.nq)
        self.posture_gain = None
        for k, level in enumerate(ctrl.levels):
            for task in level:
                if isinstance(task, cq.PointTask):
                    cost = float(task.cost[0])
                    if not np.allclose(task.cost, cost):
                        raise ValueError(f"{task.name}: the peers need one cost per toe task")
                    self.toes.append(
                        (task.name, task.frame, task.relative_to, task.gain, weights[k] * cost)
                    )
                elif isinstance(task, cq.PostureTask):
                    dofs = [robot.joint_index(j) for j in task.joints]
                    self.posture_cost[dofs] = weights[k] * task.cost
                    self.posture_target[dofs] = task.target
                    if self.posture_gain not in (None, task.gain):
                        raise ValueError("the peers need one gain for every posture")
                    self.posture_gain = task.gain
        self.axes = {task.name: task.axes for task in ctrl.tasks if isinstance(task, cq.PointTask)}
        self.frozen = np.array(
            sorted(
                [robot.joint_index(j) for j in sc.locked]
                + [robot.joint_index(j) for j in sc.prescribed_joints]
            )
        )
        self.couplings = [(c.row(robot), c.value) for c in sc.couplings]
        self.task_index = {name: replay.point_tasks.index(name) for name, *_ in self.toes}
        self._gain = {name: gain for name, _, _, gain, _ in self.toes}

    def position_cost(self, name: str, weight: float) -> list[float]:
        """Per-axis position cost of toe ``name``: ``weight`` on its axes, 0 elsewhere."""
        return [weight if a in self.axes[name] else 0.0 for a in "xyz"]

    def shifted_goal(self, k: int, name: str) -> np.ndarray:
        """Goal of toe ``name`` at step ``k`` shifted by ``v_d/λ`` (full ``(3,)``)."""
        j = self.task_index[name]
        return self.replay.goal_position[k, j] + self.replay.goal_velocity[k, j] / self._gain[name]


def _in_plane(goal: np.ndarray, p: np.ndarray, normal: np.ndarray, axes: str) -> np.ndarray:
    """``goal`` with its free coordinates moved so that ``goal − p ⟂ normal``.

    A task on ``"xz"`` leaves y free: the y of ``goal`` is chosen so that the wanted
    displacement lies in the plane the toe can move in (normal ``normal``).
    """
    if axes == "xyz":
        return goal
    free = [i for i, a in enumerate("xyz") if a not in axes]
    if len(free) != 1 or abs(normal[free[0]]) < 1e-9:
        return goal
    (i,) = free
    out = goal.copy()
    d = goal - p
    d[i] = 0.0
    out[i] = p[i] - (normal @ d) / normal[i]
    return out


class _MinkLinear(mink.Task):
    r"""A linear relation between joints, :math:`C q = v`, as a mink task (mink has
    no joint coupling of its own; used as an equality constraint)."""

    def __init__(self, row: np.ndarray, value: float) -> None:
        super().__init__(cost=np.ones(1), gain=1.0)
        self.row = np.asarray(row, dtype=float).reshape(1, -1)
        self.value = float(value)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """:math:`C q - v`."""
        return self.row @ configuration.q - self.value

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """:math:`C`."""
        return self.row


class MinkPeer:
    """The skate's weighted problem in mink (MuJoCo kinematics, ``mink.solve_ik``).

    Parameters
    ----------
    spec
        The problem.
    solver
        qpsolvers backend mink solves with.
    """

    name = "mink"

    def __init__(self, spec: ProblemSpec, solver: str = "daqp") -> None:
        self.spec = spec
        self.solver = solver
        model = spec.robot.mj_model
        self.configuration = mink.Configuration(model)
        self.tasks: list[mink.Task] = []
        self.toe_tasks: list[tuple[str, mink.RelativeFrameTask, str]] = []
        for name, frame, ref, gain, weight in spec.toes:
            axes = spec.axes[name]
            cost = spec.position_cost(name, weight)
            task = mink.RelativeFrameTask(
                frame_name=frame,
                frame_type="body",
                root_name=ref,
                root_type="body",
                position_cost=cost,
                orientation_cost=0.0,
                gain=gain * spec.dt,
            )
            self.tasks.append(task)
            self.toe_tasks.append((name, task, axes))
        self.posture = mink.PostureTask(
            model, cost=spec.posture_cost, gain=spec.posture_gain * spec.dt
        )
        self.posture.set_target(spec.posture_target)
        self.tasks.append(self.posture)
        self.limits = [mink.ConfigurationLimit(model, gain=1.0)]
        self.constraints: list[mink.Task] = [
            mink.DofFreezingTask(model, dof_indices=[int(j) for j in spec.frozen])
        ]
        self.constraints += [_MinkLinear(row, value) for row, value in spec.couplings]
        robot = spec.robot
        self._ids = {
            name: (robot.body_id(frame), robot.body_id(ref)) for name, frame, ref, _, _ in spec.toes
        }

    def set_targets(self, k: int) -> None:
        """Toe targets of step ``k`` (after :meth:`mink.Configuration.update`)."""
        conf = self.configuration
        data = conf.data
        for name, task, axes in self.toe_tasks:
            current = conf.get_transform(task.frame_name, "body", task.root_name, "body")
            pose = current.wxyz_xyz.copy()
            goal = self.spec.shifted_goal(k, name)
            if axes != "xyz":
                frame, root = self._ids[name]
                # The toe's local y in the root frame: the normal of its plane of motion.
                normal = data.xmat[root].reshape(3, 3).T @ data.xmat[frame].reshape(3, 3)[:, 1]
                goal = _in_plane(goal, pose[4:], normal, axes)
            pose[4:] = goal
            task.set_target(mink.SE3(wxyz_xyz=pose))

    def step(self, k: int) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """One full step from the recorded step ``k``.

        Returns
        -------
        q_next, split
            The configuration after the step, and the ns spent in the configuration
            update, the target updates, ``mink.solve_ik`` and the integration.
        """
        spec = self.spec
        clock = time.perf_counter_ns
        t0 = clock()
        self.configuration.update(spec.replay.q_eval(k))
        t1 = clock()
        self.set_targets(k)
        t2 = clock()
        v = mink.solve_ik(
            self.configuration,
            self.tasks,
            spec.dt,
            self.solver,
            damping=spec.damping,
            limits=self.limits,
            constraints=self.constraints,
        )
        t3 = clock()
        q_next = self.configuration.integrate(v, spec.dt)
        return q_next, (t1 - t0, t2 - t1, t3 - t2, clock() - t3)


class PinkPeer:
    """The skate's weighted problem in pink (pinocchio kinematics, ``pink.solve_ik``).

    Parameters
    ----------
    spec
        The problem.
    solver
        qpsolvers backend pink solves with.
    """

    name = "pink"

    def __init__(self, spec: ProblemSpec, solver: str = "daqp") -> None:
        self.spec = spec
        self.solver = solver
        robot = spec.robot
        model = robot.pin_model
        self.model = model
        self.configuration = pink.Configuration(model, model.createData(), spec.replay.q[0])
        self.tasks: list[pink.tasks.Task] = []
        self.toe_tasks: list[tuple[str, FrameTask, str, str]] = []
        for name, frame, ref, gain, weight in spec.toes:
            axes = spec.axes[name]
            cost = spec.position_cost(name, weight)
            task = FrameTask(frame, position_cost=cost, orientation_cost=0.0, gain=gain * spec.dt)
            self.tasks.append(task)
            self.toe_tasks.append((name, task, axes, ref))
        self.posture = PinkPostureTask(cost=spec.posture_cost, gain=spec.posture_gain * spec.dt)
        self.posture.set_target(spec.posture_target)
        self.tasks.append(self.posture)
        self.limits = [pink.limits.ConfigurationLimit(model, config_limit_gain=1.0)]
        nv = model.nv
        select = np.zeros((spec.frozen.size, nv))
        select[np.arange(spec.frozen.size), spec.frozen] = 1.0
        neutral = pin.neutral(model)
        # Frozen joints: S (q ⊖ q_k) = 0, with q_k updated every step.
        self.freeze = LinearHolonomicTask(select, np.zeros(spec.frozen.size), neutral.copy())
        self.constraints: list[pink.tasks.Task] = [self.freeze]
        for row, value in spec.couplings:
            self.constraints.append(
                LinearHolonomicTask(row.reshape(1, -1), np.array([value]), neutral.copy())
            )

    def set_targets(self, k: int) -> None:
        """Toe targets of step ``k`` in the world (after the configuration update)."""
        conf = self.configuration
        for name, task, axes, ref in self.toe_tasks:
            world_ref = conf.get_transform_frame_to_world(ref)
            current = conf.get_transform_frame_to_world(task.frame)
            goal = self.spec.shifted_goal(k, name)
            if axes != "xyz":
                p_rel = world_ref.actInv(current).translation
                normal = world_ref.rotation.T @ current.rotation[:, 1]
                goal = _in_plane(goal, p_rel, normal, axes)
            task.set_target(pin.SE3(current.rotation, world_ref.act(goal)))

    def step(self, k: int) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """One full step from the recorded step ``k``.

        Returns
        -------
        q_next, split
            The configuration after the step, and the ns spent in the configuration
            update, the target updates, ``pink.solve_ik`` and the integration.
        """
        spec = self.spec
        clock = time.perf_counter_ns
        t0 = clock()
        q = spec.replay.q_eval(k)
        self.configuration.update(q)
        t1 = clock()
        self.freeze.q_0 = q
        self.set_targets(k)
        t2 = clock()
        v = pink.solve_ik(
            self.configuration,
            self.tasks,
            spec.dt,
            self.solver,
            damping=spec.damping,
            limits=self.limits,
            constraints=self.constraints,
            safety_break=False,
        )
        t3 = clock()
        q_next = self.configuration.integrate(v, spec.dt)
        return q_next, (t1 - t0, t2 - t1, t3 - t2, clock() - t3)


class MinkPointTaskPeer(MinkPeer):
    """mink's ``solve_ik`` on chester_qp's own :class:`~chester_qp.PointTask` toes.

    chester_qp's tasks are :class:`mink.Task` objects, so mink can solve them as they
    are. With everything else as in :class:`MinkPeer`, this is chester_qp's weighted
    problem term for term: it checks the weights, damping and constraints of the
    peers, independently of how mink's frame tasks define a position error.
    """

    name = "mink + cq.PointTask"

    def __init__(self, spec: ProblemSpec, solver: str = "daqp") -> None:
        super().__init__(spec, solver)
        sc = spec.replay.scenario
        self.points = [sc.task(name) for name, *_ in spec.toes]
        for task in self.points:
            task.set_dt(spec.dt)
        self.tasks = [*self.points, self.posture]

    def set_targets(self, k: int) -> None:
        """The recorded goals of step ``k``, given to the scenario's point tasks."""
        self.spec.replay.apply(k, None)
