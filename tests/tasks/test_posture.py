"""PostureTask: its Jacobian against finite differences, the wanted change of a step
and its targets."""

import mink
import numpy as np
import pytest
from conftest import JACOBIAN_TOL, finite_difference_jacobian, random_configuration

import chester_qp as cq
from chester_qp.tasks import PostureTask
from chester_qp.tasks.posture import posture_rows

N_CONFIGURATIONS = 20
DT = 0.01


def test_posture_task_jacobian_matches_finite_differences(robot, rng):
    task = PostureTask(
        {"front_right_foot": -1.5, "world_yaw": 0.3, "attach-board": 0.0, "base_vert": 0.1},
        gain=10.0,
    )
    configuration = mink.Configuration(robot.mj_model)
    for _ in range(N_CONFIGURATIONS):
        q = random_configuration(robot, rng)
        configuration.update(q)
        fd = finite_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(
            task.compute_jacobian(configuration), fd, atol=JACOBIAN_TOL, rtol=0
        )


def test_posture_task_rows(robot, rng):
    task = PostureTask({"front_left_foot": -1.0, "rear_right_leg": 0.5}, gain=10.0)
    task.set_target([-1.2, 0.4], velocity=[0.5, -0.5])
    configuration = mink.Configuration(robot.mj_model)
    q = random_configuration(robot, rng)
    configuration.update(q)
    _, wanted = task.rows(configuration, DT)
    current = q[[robot.joint_index("front_left_foot"), robot.joint_index("rear_right_leg")]]
    expected = DT * (np.array([0.5, -0.5]) - 10.0 * (current - [-1.2, 0.4]))
    np.testing.assert_allclose(wanted, expected, atol=1e-14, rtol=0)


def test_posture_set_target_by_name_keeps_the_others():
    task = PostureTask({"front_left_foot": -1.0, "rear_left_foot": -2.0})
    task.set_target({"rear_left_foot": -0.5})
    np.testing.assert_array_equal(task.target, [-1.0, -0.5])
    with pytest.raises(cq.UnknownNameError, match="'front_right_foot'"):
        task.set_target({"front_right_foot": 0.0})


def test_posture_needs_joints():
    with pytest.raises(cq.TaskDefinitionError, match="non-empty"):
        PostureTask({})


# -- the compiled kernel, against its docstring's statement --------------------------

KERNEL_TOL = 1e-12  # a few ulps of values of order 1: the kernel sums in another order


def test_posture_rows_kernel(rng):
    nv = 8
    dofs = np.array([5, 1, 6])
    rows = np.array([2, 3, 4])
    cost, target, velocity = rng.uniform(0.5, 2, 3), rng.normal(size=3), rng.normal(size=3)
    # A free joint first: q has one coordinate more than Δq, so each joint's value
    # sits one place further in q than its dof in Δq.
    coordinates = dofs + 1
    qpos = rng.normal(size=nv + 1)
    A, r, E = np.zeros((5, nv)), np.zeros(5), np.zeros(5)
    posture_rows(qpos, coordinates, dofs, rows, cost, 3.0, target, velocity, 0.01, A, r, E)
    expected = np.zeros((5, nv))
    expected[rows, dofs] = cost
    np.testing.assert_array_equal(A, expected)
    error = qpos[coordinates] - target
    expected_r = cost * 0.01 * (velocity - 3.0 * error)
    np.testing.assert_allclose(r[rows], expected_r, rtol=0, atol=KERNEL_TOL)
    np.testing.assert_allclose(E[rows], error, rtol=0, atol=KERNEL_TOL)
    assert np.all(r[:2] == 0.0)
