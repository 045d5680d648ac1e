"""Plain mink tasks in a level keep mink's meaning: its cost and gain α, its
Levenberg–Marquardt damping (as rows of the level), and mink's range of gains."""

import mink
import numpy as np
import pytest
from conftest import bent_configuration

import chester_qp as cq
from chester_qp.control.stack import TaskStack

DT = 0.01
MINK_TOL = 1e-9  # the same QP, two assemblies: round-off of DAQP on a 20-dof problem


def _posture(robot, lm_damping):
    task = mink.PostureTask(robot.mj_model, cost=1.0, gain=0.5, lm_damping=lm_damping)
    target = bent_configuration(robot)
    target[robot.joint_index("front_right_leg")] += 0.8  # far enough that μ is large
    task.set_target(target)
    return task


@pytest.mark.parametrize("lm_damping", [0.0, 2.0])
def test_weighted_step_equals_mink_with_its_lm_damping(robot, lm_damping):
    q = bent_configuration(robot)
    task = _posture(robot, lm_damping)
    controller = cq.Controller(robot, [[task]], mode="weighted", damping=1e-6)
    q_next, _ = controller.step(q, DT)
    velocity = mink.solve_ik(
        mink.Configuration(robot.mj_model, q), [task], DT, solver="daqp", damping=1e-6
    )
    assert np.max(np.abs(q + velocity * DT - q_next)) <= MINK_TOL


def test_lm_damping_takes_nv_rows_of_its_level(robot):
    task = _posture(robot, 2.0)
    stack = TaskStack([[task]], robot.mj_model)
    assert stack.rows == 2 * robot.nq
    configuration = mink.Configuration(robot.mj_model, bent_configuration(robot))
    A, r = stack.evaluate(configuration, DT)
    jac, _, mu = task.compute_qp_residual(configuration)
    assert mu > 0
    np.testing.assert_array_equal(A[: robot.nq], jac)
    np.testing.assert_array_equal(A[robot.nq :], np.sqrt(mu) * np.eye(robot.nq))
    np.testing.assert_array_equal(r[robot.nq :], 0.0)


@pytest.mark.parametrize("gain", [-0.1, 1.5, 20.0])
def test_a_mink_gain_outside_minks_range_is_refused(robot, gain):
    task = mink.PostureTask(robot.mj_model, cost=1.0)
    task.set_target(bent_configuration(robot))
    task.gain = gain  # mink checks it only in the constructor
    with pytest.raises(cq.TaskDefinitionError, match=r"outside mink's range \[0, 1\].*1/s"):
        cq.Controller(robot, [[task]])


def test_lm_damping_set_after_building_is_an_error_not_ignored(robot):
    task = _posture(robot, 0.0)
    controller = cq.Controller(robot, [[task]], mode="weighted")
    task.lm_damping = 1.0
    with pytest.raises(cq.TaskDefinitionError, match="lm_damping"):
        controller.step(bent_configuration(robot), DT)
