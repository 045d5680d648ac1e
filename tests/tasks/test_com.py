"""ComTask: the robot's centre of mass against mink's ComTask and MuJoCo, its Jacobian
against central differences in the tangent space, its targets, and steps in hqp,
weighted and mink.solve_ik."""

from pathlib import Path

import mink
import mujoco
import numpy as np
import pytest
from conftest import FD_STEP, JACOBIAN_TOL, bent_configuration, random_configuration

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks.point import AxisRows

FLOATING = Path(__file__).parent / "models" / "floating_leg.xml"
DT = 0.01
MINK_TOL = 1e-9  # the same quantities, computed by two codes: round-off of values of order 1

# Two trees: the robot (body 1) and a box of its own. mink's ComTask and this task both
# take the tree of body 1 (data.subtree_com[1]), not the box.
TWO_TREES = """
<mujoco>
  <worldbody>
    <body name="robot" pos="0 0 0.5">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1" mass="2"/>
      <body name="leg" pos="0.1 0 -0.1">
        <joint name="hip" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0.05 -0.2" size="0.02" mass="0.5"/>
      </body>
    </body>
    <body name="box" pos="1 0 0.1">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1" mass="5"/>
    </body>
  </worldbody>
</mujoco>
"""


def _floating_configuration(model, rng, scale=1.0):
    """qpos0 moved by a random tangent vector, hinges and slides within their limits."""
    q = model.qpos0.copy()
    mujoco.mj_integratePos(model, q, scale * rng.normal(size=model.nv), 1.0)
    for j in np.flatnonzero(model.jnt_limited):
        q[model.jnt_qposadr[j]] = rng.uniform(*model.jnt_range[j])
    return q


def tangent_difference_jacobian(task, configuration, q, h=FD_STEP):
    """Central differences of ``task.compute_error`` along q(ε) = mj_integratePos(q, ε e_i)."""
    model = configuration.model
    columns = []
    for i in range(model.nv):
        ends = []
        for sign in (1.0, -1.0):
            moved, step = q.copy(), np.zeros(model.nv)
            step[i] = sign * h
            mujoco.mj_integratePos(model, moved, step, 1.0)
            configuration.update(moved)
            ends.append(task.compute_error(configuration))
        columns.append((ends[0] - ends[1]) / (2 * h))
    configuration.update(q)
    return np.stack(columns, axis=1)


def _models():
    return {
        "floating": mujoco.MjModel.from_xml_path(str(FLOATING)),
        "two trees": mujoco.MjModel.from_xml_string(TWO_TREES),
    }


@pytest.mark.parametrize("which", ["floating", "two trees"])
@pytest.mark.parametrize("axes", ["xyz", "xy", "z"])
def test_jacobian_matches_finite_differences(rng, which, axes):
    model = _models()[which]
    task = cq.ComTask(axes=axes, gain=2.0)
    task.set_target(rng.normal(size=3))
    configuration = mink.Configuration(model)
    for _ in range(5):
        q = _floating_configuration(model, rng, scale=2.0)
        configuration.update(q)
        fd = tangent_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(
            task.compute_jacobian(configuration), fd, atol=JACOBIAN_TOL, rtol=0
        )


@pytest.mark.parametrize("which", ["floating", "two trees"])
def test_error_and_jacobian_equal_minks(rng, which):
    model = _models()[which]
    configuration = mink.Configuration(model)
    ours, theirs = cq.ComTask(), mink.ComTask(cost=1.0)
    for _ in range(10):
        configuration.update(_floating_configuration(model, rng, scale=2.0))
        target = rng.normal(size=3)
        ours.set_target(target)
        theirs.set_target(target)
        np.testing.assert_allclose(
            ours.compute_error(configuration), theirs.compute_error(configuration), atol=MINK_TOL
        )
        np.testing.assert_allclose(
            ours.compute_jacobian(configuration),
            theirs.compute_jacobian(configuration),
            atol=MINK_TOL,
        )
        np.testing.assert_allclose(
            ours.position(configuration), configuration.data.subtree_com[1], atol=1e-14
        )


def test_error_and_jacobian_equal_minks_on_chester(robot, rng):
    configuration = mink.Configuration(robot.mj_model)
    ours, theirs = cq.ComTask(axes="xy"), mink.ComTask(cost=1.0)
    for _ in range(10):
        q = random_configuration(robot, rng)
        configuration.update(q)
        target = rng.normal(size=3)
        ours.set_target(target)
        theirs.set_target(target)
        np.testing.assert_allclose(
            ours.compute_error(configuration), theirs.compute_error(configuration)[:2], atol=1e-12
        )
        np.testing.assert_allclose(
            ours.compute_jacobian(configuration),
            theirs.compute_jacobian(configuration)[:2],
            atol=1e-12,
        )
        fd = tangent_difference_jacobian(ours, configuration, q)
        np.testing.assert_allclose(
            ours.compute_jacobian(configuration), fd, atol=JACOBIAN_TOL, rtol=0
        )


def test_rows_are_the_feedforward_plus_feedback_change(robot, rng):
    configuration = mink.Configuration(robot.mj_model, bent_configuration(robot))
    task = cq.ComTask(axes="xz", gain=20.0, cost=[2.0, 0.5])
    c = task.position(configuration)
    target, velocity = c + [0.01, 0.02, -0.03], np.array([0.1, -0.2, 0.3])
    task.set_target(target, velocity)
    jac, wanted = task.rows(configuration, DT)
    expected = DT * (velocity[[0, 2]] - 20.0 * (c - target)[[0, 2]])
    np.testing.assert_allclose(wanted, [2.0, 0.5] * expected, atol=1e-14, rtol=0)
    np.testing.assert_allclose(
        jac, [[2.0], [0.5]] * task.compute_jacobian(configuration), atol=0, rtol=0
    )


def test_the_centre_of_mass_is_on_the_compiled_path(robot):
    task = cq.ComTask()
    task.set_target(np.zeros(3))
    stack = TaskStack([[task]], robot.mj_model)
    assert any(isinstance(g, AxisRows) for g in stack.groups)
    assert not stack.needs_com  # no mj_comPos: the kernel reads xipos


def test_points_and_the_centre_of_mass_share_one_evaluation(robot):
    # One AxisRows group (one kernel call a step) for both types, each row the same as
    # the task's alone.
    configuration = mink.Configuration(robot.mj_model, bent_configuration(robot))
    com = cq.ComTask(axes="xy", gain=5.0, cost=[2.0, 0.5])
    com.set_target(com.position(configuration) + [0.01, -0.02, 0.0], [0.1, 0.0, 0.0])
    point = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    point.set_target(point.position(configuration) + 0.01)
    stack = TaskStack([[point], [com]], robot.mj_model)
    assert [type(g) for g in stack.groups] == [AxisRows]
    A, r = stack.evaluate(configuration, DT)
    for task, rows in zip((point, com), stack.task_slices):
        jac, wanted = task.rows(configuration, DT)
        np.testing.assert_allclose(A[rows], jac, rtol=0, atol=1e-15)
        np.testing.assert_allclose(r[rows], wanted, rtol=0, atol=1e-15)


def test_targets_and_definitions_are_checked():
    task = cq.ComTask(axes="xy", name="balance")
    assert task.missing_target() == "set_target() was never called"
    task.set_target([0.1, 0.2, 0.3], [1.0, 2.0, 3.0])  # full vectors: x and y are taken
    np.testing.assert_array_equal(task.target_position, [0.1, 0.2])
    np.testing.assert_array_equal(task.target_velocity, [1.0, 2.0])
    task.set_target(np.array([0.1, 0.2]))
    np.testing.assert_array_equal(task.target_velocity, [0.0, 0.0])  # a still target
    with pytest.raises(cq.InvalidInputError, match=r"balance: target position must have 2"):
        task.set_target([0.1])
    with pytest.raises(cq.InvalidInputError, match=r"balance: target velocity must be finite"):
        task.set_target([0.1, 0.2], [np.nan, 0.0])
    with pytest.raises(cq.TaskDefinitionError, match=r"ComTask: axes must be a non-empty"):
        cq.ComTask(axes="")
    with pytest.raises(cq.TaskDefinitionError, match="gain"):
        cq.ComTask(gain=-1.0)


def test_a_robot_without_mass_is_refused():
    # MuJoCo gives every moving body a mass: a massless robot is fixed (or absent).
    for xml in ('<body name="plate"/>', ""):
        model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{xml}</worldbody></mujoco>")
        task = cq.ComTask()
        task.set_target(np.zeros(3))
        with pytest.raises(cq.TaskDefinitionError, match=r"ComTask 'com'.*has no mass"):
            task.compute_error(mink.Configuration(model))


def test_a_step_inside_mink_closes_a_fifth_of_the_error(rng):
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    task = cq.ComTask(gain=20.0)
    goal = task.position(configuration) + [0.01, -0.01, 0.005]
    task.set_target(goal)
    task.set_dt(DT)
    before = task.compute_error(configuration)
    velocity = mink.solve_ik(configuration, [task], DT, solver="daqp", damping=1e-10)
    configuration.integrate_inplace(velocity, DT)
    np.testing.assert_allclose(task.compute_error(configuration), 0.8 * before, atol=1e-5)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_steps_on_chester_below_a_toe(robot, mode):
    q = bent_configuration(robot)
    toe = cq.PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to))
    com = cq.ComTask(axes="xy", gain=10.0)
    configuration = mink.Configuration(robot.mj_model, q)
    com.set_target(com.position(configuration) + [0.01, -0.005, 0.0])
    controller = cq.Controller(robot, [[toe], [com]], [cq.JointLimits()], mode=mode)
    start = np.linalg.norm(com.compute_error(configuration))
    for _ in range(30):
        q, info = controller.step(q, DT)
    configuration.update(q)
    assert np.linalg.norm(com.compute_error(configuration)) < 0.05 * start
    assert info.task_residuals["front_right_toe"] < 1e-6  # the toe above it holds


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_steps_on_a_floating_base_in_both_modes(rng, mode):
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    robot = cq.Robot(model)
    q = _floating_configuration(model, rng)
    configuration = mink.Configuration(model, q)
    com = cq.ComTask(gain=20.0)
    com.set_target(com.position(configuration) + [0.01, 0.0, -0.01])
    controller = cq.Controller(robot, [[com], [cq.DampingTask(1e-3)]], mode=mode)
    start = np.linalg.norm(com.compute_error(configuration))
    for _ in range(30):
        q, _ = controller.step(q, DT)
    configuration.update(q)
    assert np.linalg.norm(com.compute_error(configuration)) < 2e-3 * start
