"""TaskStack: the stacked rows of all tasks equal each task's own rows (its
``rows`` method, the NumPy statement of its definition), whatever mix of tasks,
references, costs and target inputs; condition numbers and the row layout."""

import mink
import numpy as np
import pytest
from conftest import random_configuration

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks import task_rows

TOL = 1e-12  # the same formulas evaluated by a kernel and by NumPy


def _mixed_levels(robot):
    toes = [
        cq.PointTask("front_left_toe_link", relative_to="world_yaw_d", axes="xz", gain=20.0),
        cq.PointTask("rear_right_toe_link", relative_to="base_link", gain=5, cost=[1, 2, 3]),
        cq.PointTask("front_right_foot_link", axes="y", gain=0.0),  # world reference
    ]
    posture = cq.PostureTask({"front_left_foot": -1.5, "rear_left_foot": -1.2}, gain=10.0)
    joints = [robot.joint_index(j) for j in ("front_left_shoulder", "rear_left_shoulder")]
    freeze = mink.DofFreezingTask(robot.mj_model, joints)  # a plain mink task
    # A point task after the posture: the point rows are not one block.
    late = cq.PointTask("rear_left_toe_link", relative_to="front_right_leg_link", gain=3.0)
    return [toes, [posture, late], [freeze]]


def _set_inputs(levels, rng):
    toes, (posture, late), _ = levels
    toes[0].set_target(rng.normal(size=2), None)  # on the axes, still
    toes[1].set_target(list(rng.normal(size=3)), rng.normal(size=3))  # a list
    goals = rng.normal(size=(2, 3))
    toes[2].set_target(goals[0], goals[1])  # full 3-vectors of a task on y only
    late.set_target(goals.T[:, 0])  # a non-contiguous view
    posture.set_target({"rear_left_foot": -1.0}, velocity=[0.1, -0.2])


def test_stacked_rows_equal_every_task_own_rows(robot, rng):
    levels = _mixed_levels(robot)
    tasks = [t for level in levels for t in level]
    stack = TaskStack(levels, robot.mj_model)
    configuration = mink.Configuration(robot.mj_model)
    for _ in range(20):
        _set_inputs(levels, rng)
        configuration.update(random_configuration(robot, rng))
        A, r = stack.evaluate(configuration, 0.01)
        for task, rows in zip(tasks, stack.task_slices):
            jac, wanted = task_rows(task, configuration, 0.01)
            np.testing.assert_allclose(A[rows], jac, rtol=0, atol=TOL)
            np.testing.assert_allclose(r[rows], wanted, rtol=0, atol=TOL)


def test_each_evaluation_returns_new_arrays(robot, rng):
    levels = _mixed_levels(robot)
    _set_inputs(levels, rng)
    stack = TaskStack(levels, robot.mj_model)
    configuration = mink.Configuration(robot.mj_model)
    configuration.update(random_configuration(robot, rng))
    A1, r1 = stack.evaluate(configuration, 0.01)
    kept = A1.copy(), r1.copy()
    configuration.update(random_configuration(robot, rng))
    A2, r2 = stack.evaluate(configuration, 0.01)
    assert A2 is not A1 and r2 is not r1
    np.testing.assert_array_equal(A1, kept[0])
    np.testing.assert_array_equal(r1, kept[1])


def test_layout_of_levels_and_tasks(robot):
    stack = TaskStack(_mixed_levels(robot), robot.mj_model)
    assert stack.sizes.tolist() == [2, 3, 1, 2, 3, 2]
    assert [(s.start, s.stop) for s in stack.level_slices] == [(0, 6), (6, 11), (11, 13)]
    assert stack.rows == 13


def test_condition_numbers_over_the_given_columns(robot, rng):
    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d")
    toe.set_target(np.zeros(3))
    leg = [robot.joint_index(f"front_right_{j}") for j in ("shoulder", "leg", "foot")]
    toe.cost = [2.0, 0.5, 0.0]  # a row of cost 0 is not controlled: it is left out
    stack = TaskStack([[toe]], robot.mj_model)
    configuration = mink.Configuration(robot.mj_model)
    q = random_configuration(robot, rng)
    configuration.update(q)
    A, _ = stack.evaluate(configuration, 0.01)
    J = robot.frame_jacobian(q, "front_right_toe_link", "world_yaw_d")[:2, leg]
    s = np.linalg.svd(J, compute_uv=False)
    # From the cost-weighted rows, with the costs divided out: the unweighted Jacobian's.
    assert stack.condition_numbers(A, [0], [np.array(leg)])[0] == pytest.approx(
        s[0] / s[-1], rel=1e-9
    )
