"""DampingTask: its rows (e = 0, J = I, r = 0) against its docstring and mink's
DampingTask, its layout on any model, and the smallest step in a last level in hqp,
weighted and mink.solve_ik."""

from pathlib import Path

import mink
import mujoco
import numpy as np
import pytest
from conftest import bent_configuration

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks.damping import DampingRows, damping_rows

FLOATING = Path(__file__).parent / "models" / "floating_leg.xml"
DT = 0.01


def test_kernel_against_its_docstring(rng):
    cost = rng.uniform(0.5, 2.0, 4)
    A, r, E = np.full((6, 4), 7.0), np.full(6, 7.0), np.full(6, 7.0)
    A[1:5] = 0.0  # the stack zeroes the task's rows
    damping_rows(1, cost, A, r, E)
    np.testing.assert_array_equal(A[1:5], np.diag(cost))
    assert not r[1:5].any() and not E[1:5].any()
    assert A[0, 0] == r[0] == E[0] == A[5, 0] == r[5] == E[5] == 7.0  # rows not named


@pytest.mark.parametrize("cost", [1.0, 0.3])
def test_rows_are_minks_damping_rows(robot, cost):
    configuration = mink.Configuration(robot.mj_model, bent_configuration(robot))
    ours = cq.DampingTask(cost=cost)
    theirs = mink.DampingTask(robot.mj_model, cost=cost)
    ours.set_dt(DT)
    jac, wanted, mu = ours.compute_qp_residual(configuration)
    jac_mink, wanted_mink, _ = theirs.compute_qp_residual(configuration)
    np.testing.assert_array_equal(jac, jac_mink)
    np.testing.assert_array_equal(wanted, wanted_mink)
    assert mu == 0.0
    np.testing.assert_array_equal(ours.compute_error(configuration), 0.0)
    np.testing.assert_array_equal(ours.compute_jacobian(configuration), np.eye(robot.nq))


def test_a_task_takes_the_dofs_of_the_model_it_meets(robot):
    task = cq.DampingTask(cost=2.0)
    floating = mujoco.MjModel.from_xml_path(str(FLOATING))
    assert task.compute_jacobian(mink.Configuration(floating)).shape == (12, 12)
    assert task.dim == 12 and task.cost.tolist() == [2.0] * 12
    task.check(robot)
    assert task.dim == robot.nq
    task.cost = 3.0
    assert task.cost.tolist() == [3.0] * robot.nq


def test_a_cost_per_dof_fits_models_with_that_many_dofs(robot):
    cost = np.linspace(0.5, 1.5, 12)
    task = cq.DampingTask(cost=cost)
    floating = mujoco.MjModel.from_xml_path(str(FLOATING))
    np.testing.assert_array_equal(task.rows(mink.Configuration(floating), DT)[0], np.diag(cost))
    with pytest.raises(cq.TaskDefinitionError, match=r"cost has 12 values.*20 dofs"):
        task.check(robot)
    with pytest.raises(cq.TaskDefinitionError, match="cost"):
        cq.DampingTask(cost=-1.0)
    with pytest.raises(cq.TaskDefinitionError, match="cost"):
        cq.DampingTask(cost=[1.0, np.nan])


def test_a_stack_not_laid_out_for_the_model_is_refused(robot):
    task = cq.DampingTask()
    with pytest.raises(cq.TaskDefinitionError, match=r"laid out for 1 dofs.*has 20"):
        TaskStack([[task]], robot.mj_model)
    task.check(robot)
    stack = TaskStack([[task]], robot.mj_model)
    assert any(isinstance(g, DampingRows) for g in stack.groups)


def _leg_controller(robot, mode, cost):
    """A toe on x and z only (2 rows) over its leg's 3 joints, every other joint locked:
    one direction of the leg is left to the damping level."""
    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", axes="xz", gain=20.0)
    leg = ["front_right_shoulder", "front_right_leg", "front_right_foot"]
    locked = [j for j in robot.joint_names if j not in leg]
    # hqp: the toe is met to its level's damping, ε/σ² ≈ 2e-7 of the step. weighted:
    # the damping level's weight trades a little of the toe for a shorter step.
    settings = {
        "hqp": {"damping": 1e-9},
        "weighted": {"damping": 1e-14, "level_weights": [1, 1e-4]},
    }
    controller = cq.Controller(
        robot, [[toe], [cq.DampingTask(cost=cost)]], [cq.JointLock(locked)], mode=mode,
        **settings[mode],
    )  # fmt: skip
    return controller, toe, [robot.joint_index(j) for j in leg]


@pytest.mark.parametrize(("mode", "tolerance"), [("hqp", 1e-7), ("weighted", 1e-5)])
def test_the_last_level_takes_the_smallest_weighted_step(robot, mode, tolerance):
    """Of the steps that meet the toe (J Δq = r), the damping picks the one of least
    ‖W Δq‖: Δq = W⁻¹ (J W⁻¹)⁺ r (here 0.025 rad away from the shortest step, W = I)."""
    q = bent_configuration(robot)
    weights = np.ones(robot.nq)
    weights[robot.joint_index("front_right_shoulder")] = 4.0  # the shoulder moves least
    controller, toe, leg = _leg_controller(robot, mode, weights)
    configuration = mink.Configuration(robot.mj_model, q)
    start = robot.frame_position(q, toe.frame, toe.relative_to)
    toe.set_target(start + [0.01, 0.0, -0.01])
    q_next, _ = controller.step(q, DT)
    jac, wanted = toe.rows(configuration, DT)
    W = weights[leg]
    expected = (np.linalg.pinv(jac[:, leg] / W) @ wanted) / W
    np.testing.assert_allclose((q_next - q)[leg], expected, atol=tolerance, rtol=0)
    shortest = np.linalg.pinv(jac[:, leg]) @ wanted
    assert np.max(np.abs(expected - shortest)) > 0.02


def test_inside_mink_it_is_minks_damping_task(robot):
    q = bent_configuration(robot)
    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to) + [0.01, 0.0, -0.01])
    ours = cq.DampingTask(cost=0.1)
    for task in (toe, ours):
        task.set_dt(DT)
    steps = [
        mink.solve_ik(
            mink.Configuration(robot.mj_model, q), [toe, damping], DT, solver="daqp", damping=0
        )
        for damping in (ours, mink.DampingTask(robot.mj_model, cost=0.1))
    ]
    np.testing.assert_allclose(steps[0], steps[1], atol=1e-12, rtol=0)
