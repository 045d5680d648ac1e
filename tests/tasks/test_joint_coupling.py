"""JointCouplingTask, a task type written as one file: its Jacobian against finite
differences, its kernel against its docstring, and that it runs on the compiled path
in both QP modes and inside mink.solve_ik."""

import mink
import numpy as np
import pytest
from conftest import (
    JACOBIAN_TOL,
    bent_configuration,
    finite_difference_jacobian,
    random_configuration,
)

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks.joint_coupling import JointCouplingRows, joint_coupling_rows

COEFFICIENTS = {"front_right_leg": 1.0, "front_right_foot": 0.5}
DT = 0.01
KERNEL_TOL = 1e-12  # a few ulps of values of order 1


def _coupling_value(robot, q):
    return sum(c * q[robot.joint_index(j)] for j, c in COEFFICIENTS.items())


def test_jacobian_matches_finite_differences(robot, rng):
    task = cq.JointCouplingTask(COEFFICIENTS, value=-0.3, gain=5.0)
    configuration = mink.Configuration(robot.mj_model)
    for _ in range(10):
        q = random_configuration(robot, rng)
        configuration.update(q)
        fd = finite_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(
            task.compute_jacobian(configuration), fd, atol=JACOBIAN_TOL, rtol=0
        )
        expected_error = _coupling_value(robot, q) + 0.3
        assert task.compute_error(configuration)[0] == pytest.approx(expected_error, abs=1e-14)


def test_kernel_against_its_docstring(rng):
    qpos, dofs = rng.normal(size=6), np.array([4, 1])
    coefficients = np.array([1.5, -0.5])
    A, r, E = np.zeros((3, 6)), np.zeros(3), np.zeros(3)
    joint_coupling_rows(qpos, dofs, coefficients, 2, 2.0, 4.0, 0.3, 0.1, DT, A, r, E)
    error = coefficients @ qpos[dofs] - 0.3
    assert E[2] == pytest.approx(error, abs=KERNEL_TOL)
    assert r[2] == pytest.approx(2.0 * DT * (0.1 - 4.0 * error), abs=KERNEL_TOL)
    np.testing.assert_array_equal(A[2, dofs], 2.0 * coefficients)
    assert not A[:2].any() and not r[:2].any()  # other rows untouched


def _controller(robot, mode):
    toe = cq.PointTask("rear_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    coupling = cq.JointCouplingTask(COEFFICIENTS, value=-0.1, gain=10.0)
    free = {"front_right_shoulder", "front_right_leg", "front_right_foot", "rear_right_shoulder"}
    free |= {"rear_right_leg", "rear_right_foot"}
    locked = [j for j in robot.joint_names if j not in free]
    ctrl = cq.Controller(
        robot,
        [[toe], [coupling]],
        [cq.JointLimits(), cq.JointLock(locked)],
        mode=mode,
    )
    return ctrl, toe, coupling


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_runs_on_the_compiled_path_below_a_toe(robot, mode):
    ctrl, toe, _ = _controller(robot, mode)
    # The stack evaluates it with the type's own compiled rows, not a fallback.
    stack = TaskStack(ctrl.levels, robot.mj_model)
    assert any(isinstance(g, JointCouplingRows) for g in stack.groups)
    q = bent_configuration(robot)
    toe_start = robot.frame_position(q, toe.frame, toe.relative_to)
    toe.set_target(toe_start)
    start_error = abs(_coupling_value(robot, q) + 0.1)
    for _ in range(100):
        q, info = ctrl.step(q, DT)
    # The coupling moved toward its value (the front right leg is free to) ...
    assert abs(_coupling_value(robot, q) + 0.1) < 0.05 * start_error
    # ... while the toe of level 0 stayed where it was (strict priority in hqp, a
    # weight of 1e-2 below it in weighted). Tolerance: 1e-6 m in hqp, 1e-4 m weighted.
    moved = np.linalg.norm(robot.frame_position(q, toe.frame, toe.relative_to) - toe_start)
    assert moved < (1e-6 if mode == "hqp" else 1e-4)
    assert "joint_coupling" in info.task_residuals


def test_inside_mink_solve_ik(robot):
    task = cq.JointCouplingTask(COEFFICIENTS, value=-0.1, gain=10.0)
    task.set_dt(DT)
    q = bent_configuration(robot)
    configuration = mink.Configuration(robot.mj_model, q)
    velocity = mink.solve_ik(configuration, [task], DT, solver="daqp", damping=1e-9)
    # One row and no other task: the least-norm step meets the wanted change exactly,
    # c·v Δt = Δt (0 − λ e). Tolerance 1e-8: the damping's share.
    c = np.zeros(robot.nq)
    for j, k in COEFFICIENTS.items():
        c[robot.joint_index(j)] = k
    error = _coupling_value(robot, q) + 0.1
    assert c @ velocity == pytest.approx(-10.0 * error, abs=1e-8)
