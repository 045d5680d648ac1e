"""Far goals: every QP backend answers a goal at any distance chester_qp accepts (1 m to
1e150 m), in both QP modes, with a finite step within the joint limits; beyond a few
metres the step no longer depends on the distance (the wanted change is capped, see
:mod:`chester_qp.control.wanted_change`)."""

import numpy as np
import pytest
from conftest import WORLD_BASE, bent_configuration

import chester_qp as cq
from chester_qp.control.wanted_change import RESIDUAL_DAMPING

DT = 0.01
FRAME = "front_right_toe_link"
DIRECTION = np.array([2.0, -1.0, -2.0]) / 3.0  # a unit vector, away from every axis
DISTANCES = [1.0, 1e3, 1e6, 1e10, 1e20, 1e50, 1e100, 1e150]
# Steps beyond the cap agree to a backend's tolerance: DAQP, quadprog and Clarabel solve
# to about 1e-9, OSQP and ProxQP to their looser stopping tolerances.
AGREE = {"daqp": 1e-7, "quadprog": 1e-7, "clarabel": 1e-6, "osqp": 1e-3, "proxqp": 1e-3}


def far_step(robot, q, mode, solver, distance):
    task = cq.PointTask(FRAME, relative_to="world_yaw_d", gain=20.0)
    task.set_target(robot.frame_position(q, FRAME, "world_yaw_d") + distance * DIRECTION)
    # The body held: the leg alone reaches for the goal, on its joint limits.
    constraints = [cq.JointLimits(), cq.JointLock(WORLD_BASE)]
    # A goal out of reach: the damping that grows with the residual keeps the step's
    # trust in the leg's linearisation (without it the capped step still answers, but
    # may overshoot the leg's reach and move the toe away).
    ctrl = cq.Controller(
        robot, [[task]], constraints, mode=mode, solver=solver, residual_damping=RESIDUAL_DAMPING
    )
    q_next, info = ctrl.step(q, DT)
    return q_next, info, task.name


@pytest.mark.parametrize("solver", cq.installed_solvers())
@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_every_backend_answers_a_goal_at_any_distance(robot, mode, solver):
    q = bent_configuration(robot)
    steps = {}
    for distance in DISTANCES:
        q_next, info, name = far_step(robot, q, mode, solver, distance)
        assert np.all(np.isfinite(q_next)), distance
        assert np.all(q_next >= robot.lower - 1e-9) and np.all(q_next <= robot.upper + 1e-9)
        assert info.fallback_solver is None, distance
        assert name in info.out_of_reach, distance
        steps[distance] = q_next - q
    # The toe moves toward the goal (the step is the least-squares best, not nothing).
    toe = robot.frame_position(q, FRAME, "world_yaw_d")
    moved = robot.frame_position(q + steps[1e150], FRAME, "world_yaw_d") - toe
    assert moved @ DIRECTION > 1e-3
    # Past the cap the goal's distance no longer matters.
    for distance in DISTANCES[2:]:
        assert np.max(np.abs(steps[distance] - steps[1e150])) <= AGREE.get(solver, 1e-3)
