"""PointTask: its Jacobian against finite differences of its own error, the wanted change
of a step, mink compatibility, the checks of its inputs (targets, axes, gains, costs,
offsets), and sites, points at an offset and chains with free and ball joints."""

import math
from pathlib import Path

import mink
import mujoco
import numpy as np
import pytest
from conftest import (
    FD_STEP,
    JACOBIAN_TOL,
    bent_configuration,
    finite_difference_jacobian,
    random_configuration,
)
from mink.exceptions import IntegrationTimestepNotSet

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks import PointTask, PostureTask, task_rows
from chester_qp.tasks.point import point_rows

N_CONFIGURATIONS = 20
DT = 0.01


POINT_CASES = [
    ("front_right_toe_link", "x", None),
    ("front_right_toe_link", "xz", "world_yaw_d"),
    ("front_right_toe_link", "xyz", "world_yaw_d"),
    ("rear_left_toe_link", "xz", None),
    ("rear_right_toe_link", "xyz", "base_link"),  # the reference moves with the base
    ("board", "yz", "base_link"),
    ("front_left_toe_link", "xyz", "rear_right_foot_link"),  # the reference turns with a leg
    ("world_yaw_d", "xyz", "front_right_foot_link"),
]


@pytest.mark.parametrize(("frame", "axes", "relative_to"), POINT_CASES)
def test_point_task_jacobian_matches_finite_differences(robot, rng, frame, axes, relative_to):
    task = PointTask(frame, relative_to=relative_to, axes=axes, gain=5.0)
    task.set_target(rng.uniform(-0.3, 0.3, 3))
    configuration = mink.Configuration(robot.mj_model)
    for _ in range(N_CONFIGURATIONS):
        q = random_configuration(robot, rng)
        configuration.update(q)
        jac = task.compute_jacobian(configuration)
        assert jac.shape == (len(axes), robot.nq)
        fd = finite_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(jac, fd, atol=JACOBIAN_TOL, rtol=0)


@pytest.mark.parametrize(("frame", "axes", "relative_to"), POINT_CASES)
def test_point_task_error_and_jacobian_agree_with_the_robot(robot, rng, frame, axes, relative_to):
    """A second opinion: the Robot's own frame kinematics, on the task's axes."""
    rows = ["xyz".index(a) for a in axes]
    task = PointTask(frame, relative_to=relative_to, axes=axes)
    target = rng.uniform(-0.3, 0.3, 3)
    task.set_target(target)
    configuration = mink.Configuration(robot.mj_model)
    for _ in range(5):
        q = random_configuration(robot, rng)
        configuration.update(q)
        p = robot.frame_position(q, frame, relative_to)
        # Same kinematics on both sides: agreement to round-off.
        np.testing.assert_allclose(
            task.compute_error(configuration), (p - target)[rows], atol=1e-12, rtol=0
        )
        np.testing.assert_allclose(
            task.compute_jacobian(configuration),
            robot.frame_jacobian(q, frame, relative_to)[rows],
            atol=1e-12,
            rtol=0,
        )


def test_point_task_rows_are_the_feedforward_plus_feedback_change(robot, rng):
    """r = dt W (v_d − λ e), rows W J: the definition in the task's docstring."""
    cost = np.array([2.0, 0.5])
    task = PointTask("rear_right_toe_link", relative_to="world_yaw_d", axes="xz", gain=20.0)
    task.cost = cost
    configuration = mink.Configuration(robot.mj_model)
    q = random_configuration(robot, rng)
    configuration.update(q)
    p = robot.frame_position(q, "rear_right_toe_link", "world_yaw_d")
    target, velocity = p + [0.01, 0.02, -0.03], np.array([0.1, -0.2, 0.3])
    task.set_target(target, velocity)
    jac, wanted = task_rows(task, configuration, DT)
    expected = DT * (velocity[[0, 2]] - 20.0 * (p - target)[[0, 2]])
    np.testing.assert_allclose(wanted, cost * expected, atol=1e-14, rtol=0)
    np.testing.assert_allclose(
        jac, cost[:, None] * task.compute_jacobian(configuration), atol=0, rtol=0
    )


# -- inside mink -------------------------------------------------------------------------


def test_point_task_is_a_mink_task_that_mink_solve_ik_serves(robot):
    q = bent_configuration(robot)
    configuration = mink.Configuration(robot.mj_model, q)
    task = PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=20.0)
    assert isinstance(task, mink.Task)
    start = robot.frame_position(q, task.frame, task.relative_to)
    goal = start + np.array([0.01, -0.005, 0.008])
    task.set_target(goal)
    task.set_dt(DT)
    velocity = mink.solve_ik(configuration, [task], DT, solver="daqp", damping=1e-10)
    q_next = configuration.integrate(velocity, DT)
    # One step of gain 20 at dt 0.01 removes 20 % of the error to first order; the
    # error left is 80 % of it plus a second-order term of about |Δq|², here < 1e-5 m.
    before = np.linalg.norm(start - goal)
    after = np.linalg.norm(robot.frame_position(q_next, task.frame, task.relative_to) - goal)
    assert after == pytest.approx(0.8 * before, abs=1e-5)
    # The linear model is met: J Δq = r to the damping's relative size (1e-10 / σ²).
    jac, wanted = task.rows(configuration, DT)
    np.testing.assert_allclose(jac @ (velocity * DT), wanted, atol=1e-9, rtol=0)


def test_mink_without_set_dt_raises_its_own_error(robot):
    configuration = mink.Configuration(robot.mj_model, bent_configuration(robot))
    point = PointTask("front_right_toe_link", relative_to="world_yaw_d")
    point.set_target([0.1, -0.1, -0.2])
    posture = PostureTask({"front_right_foot": -1.5})
    for task in (point, posture):
        with pytest.raises(IntegrationTimestepNotSet):
            mink.solve_ik(configuration, [task], DT, solver="daqp")


def test_mink_without_a_target_names_set_target(robot):
    configuration = mink.Configuration(robot.mj_model, bent_configuration(robot))
    task = PointTask("front_right_toe_link")
    task.set_dt(DT)
    with pytest.raises(cq.ChesterError, match=r"'front_right_toe'.*set_target\(\)"):
        mink.solve_ik(configuration, [task], DT, solver="daqp")


# -- targets -----------------------------------------------------------------------------


@pytest.mark.parametrize(("axes", "rows"), [("x", [0]), ("y", [1]), ("xz", [0, 2]), ("yz", [1, 2])])
def test_set_target_takes_the_axes_values_or_a_full_vector(axes, rows):
    full_p, full_v = np.array([0.1, 0.2, 0.3]), np.array([-1.0, -2.0, -3.0])
    a = PointTask("board", axes=axes)
    a.set_target(full_p, full_v)
    b = PointTask("board", axes=axes)
    b.set_target(full_p[rows], full_v[rows])
    for task in (a, b):
        np.testing.assert_array_equal(task.target_position, full_p[rows])
        np.testing.assert_array_equal(task.target_velocity, full_v[rows])


def test_set_target_without_velocity_means_a_still_target():
    task = PointTask("board", axes="xyz")
    task.set_target([0.1, 0.2, 0.3], [1.0, 1.0, 1.0])
    task.set_target([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(task.target_velocity, np.zeros(3))


def test_set_target_of_the_wrong_size_names_the_axes():
    task = PointTask("board", axes="xyz", name="plank")
    with pytest.raises(cq.InvalidInputError, match=r"plank.*target position.*'xyz'"):
        task.set_target([0.1, 0.2])
    with pytest.raises(cq.InvalidInputError, match=r"target velocity"):
        PointTask("board", axes="xz").set_target([0.1, 0.2], [1.0, 2.0, 3.0, 4.0])


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_targets_are_refused(bad):
    with pytest.raises(cq.ChesterError, match=r"board: target position .*finite"):
        PointTask("board").set_target([0.1, bad, 0.3])
    with pytest.raises(cq.ChesterError, match=r"board: target .*velocity.*finite"):
        PointTask("board").set_target([0.1, 0.2, 0.3], [0.0, bad, 0.0])
    with pytest.raises(cq.ChesterError, match=r"elbow: targets .*finite"):
        PostureTask({"front_left_foot": bad}, name="elbow")
    posture = PostureTask({"front_left_foot": -1.0}, name="elbow")
    with pytest.raises(cq.ChesterError, match=r"elbow: targets .*finite"):
        posture.set_target([bad])


# -- definitions -------------------------------------------------------------------------


@pytest.mark.parametrize("axes", ["zx", "", "xw", "xx", "XYZ", "yx"])
def test_bad_axes_are_refused_naming_them(axes):
    with pytest.raises(cq.ChesterError) as info:
        PointTask("front_right_toe_link", axes=axes)
    assert isinstance(info.value, cq.TaskDefinitionError)
    assert repr(axes) in str(info.value)
    assert "front_right_toe_link" in str(info.value)


@pytest.mark.parametrize("gain", [-1.0, -1e-9, math.nan, math.inf])
def test_bad_gains_are_refused_naming_them(gain):
    for make in (
        lambda: PointTask("front_right_toe_link", gain=gain),
        lambda: PostureTask({"front_right_foot": -1.5}, gain=gain),
    ):
        with pytest.raises(cq.TaskDefinitionError) as info:
            make()
        assert "gain" in str(info.value)
        assert repr(gain) in str(info.value)


@pytest.mark.parametrize("cost", [-1.0, math.nan, [1.0, 2.0]])
def test_bad_costs_are_refused(cost):
    with pytest.raises(cq.TaskDefinitionError, match="cost"):
        PointTask("front_right_toe_link", axes="xyz", cost=cost)


def test_default_names_drop_the_link_suffix():
    assert PointTask("front_right_toe_link").name == "front_right_toe"
    assert PointTask("board").name == "board"
    assert PointTask("board", name="plank").name == "plank"


def test_unknown_frame_is_named_when_the_task_first_meets_a_model(robot):
    configuration = mink.Configuration(robot.mj_model)
    task = PointTask("front_right_toe")
    task.set_target([0.0, 0.0, 0.0])
    with pytest.raises(cq.UnknownNameError, match="'front_right_toe'"):
        task.compute_error(configuration)


def test_targets_assigned_directly_are_checked_like_set_target():
    task = PointTask("rear_right_toe_link", relative_to="world_yaw_d", axes="xz")
    task.target_position = [0.1, 0.2, 0.3]  # a full 3-vector: its x and z are taken
    np.testing.assert_array_equal(task.target_position, [0.1, 0.3])
    with pytest.raises(cq.InvalidInputError, match="target position must be finite"):
        task.target_position = [np.nan, 0.0]
    with pytest.raises(cq.InvalidInputError, match="target velocity must have 2 values"):
        task.target_velocity = [1.0, 2.0, 3.0, 4.0]
    posture = PostureTask({"front_left_foot": -1.0, "rear_left_foot": -1.0})
    posture.target = [-1.5, -1.2]
    assert posture.target.dtype == np.float64
    with pytest.raises(cq.InvalidInputError, match="targets must have 2 values"):
        posture.target = [-1.5]
    with pytest.raises(cq.InvalidInputError, match="target velocity must be finite"):
        posture.target_velocity = [np.inf, 0.0]


@pytest.mark.parametrize("axes", ["xz", "xyz", "y"])
@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("still", [False, True])
def test_set_target_from_arrays_equals_set_target_from_lists(axes, full, still, rng):
    # Float arrays take a compiled path, lists the general one: same result, exactly.
    size = 3 if full else len(axes)
    position, velocity = rng.normal(size=size), rng.normal(size=size)
    fast = PointTask("rear_right_toe_link", axes=axes)
    slow = PointTask("rear_right_toe_link", axes=axes)
    fast.set_target(position, None if still else velocity)
    slow.set_target(list(position), None if still else list(velocity))
    np.testing.assert_array_equal(fast.target_position, slow.target_position)
    np.testing.assert_array_equal(fast.target_velocity, slow.target_velocity)
    assert fast.target_position is not position  # a copy: the caller may reuse its array


@pytest.mark.parametrize(
    ("position", "velocity", "match"),
    [
        (np.array([np.nan, 0.0]), None, "target position must be finite"),
        (np.array([0.0, 1e200]), None, "target position must be finite"),
        (np.array([0.0, 0.0]), np.array([np.inf, 0.0, 0.0]), "target velocity must be finite"),
        (np.zeros(4), None, "target position must have 2 values"),
        (np.zeros((1, 3)), None, "target position must have 2 values"),
        (np.zeros(2), np.zeros(1), "target velocity must have 2 values"),
    ],
)
def test_set_target_from_bad_arrays_names_the_problem(position, velocity, match):
    task = PointTask("rear_right_toe_link", axes="xz")
    with pytest.raises(cq.InvalidInputError, match=match):
        task.set_target(position, velocity)
    assert task.target_position is None  # nothing half-set


def test_targets_beyond_the_bound_are_refused_on_every_path():
    task = PointTask("rear_right_toe_link", axes="xz")
    with pytest.raises(cq.InvalidInputError, match="within ±1e150"):
        task.set_target([1e153, 0.0])  # a list: the general path
    with pytest.raises(cq.InvalidInputError, match="within ±1e150"):
        task.target_position = [1e300, 0.0]
    with pytest.raises(cq.InvalidInputError, match="target velocity must have 2 values"):
        task.set_target(np.zeros(2), np.zeros(0))  # an empty velocity is not "still"
    assert task.target_position is None


# -- the compiled kernel, against its docstring's statement --------------------------

KERNEL_TOL = 1e-12  # a few ulps of values of order 1: the kernel sums in another order


def test_point_rows_kernel(rng):
    n_tasks, nv = 3, 6
    positions = rng.normal(size=(n_tasks, 3))
    jacobians = rng.normal(size=(n_tasks, 3, nv))
    axes = [np.array([0, 2]), np.array([0, 1, 2]), np.array([1])]
    targets = tuple(rng.normal(size=a.size) for a in axes)
    velocities = tuple(rng.normal(size=a.size) for a in axes)
    costs = tuple(rng.uniform(0.5, 2, size=a.size) for a in axes)
    gains = (20.0, 5.0, 0.0)
    # stack rows 1.. (row 0 belongs to another task)
    # Task k reads frame frame_of[k] of the shared kinematics (not its own index).
    frame_of = [2, 0, 1]
    rows, row = [], 1
    for k, a in enumerate(axes):
        for local, axis in enumerate(a):
            rows.append((k, axis, local, row, frame_of[k]))
            row += 1
    A, r, E = np.full((row, nv), 7.0), np.full(row, 7.0), np.full(row, 7.0)
    dt = 0.01
    parameters = tuple(zip(targets, velocities, costs, gains))
    point_rows(positions, jacobians, np.array(rows), parameters, True, dt, A, r, E)
    A1, r1, E1 = A.copy(), r.copy(), E.copy()
    point_rows(positions, jacobians, np.array(rows), parameters, False, dt, A1, r1, E1)
    for k, a in enumerate(axes):
        first = 1 + sum(x.size for x in axes[:k])
        block = slice(first, first + a.size)
        c, f = costs[k], frame_of[k]
        # Unweighted: the same rows with every cost 1.
        unit = dt * (velocities[k] - gains[k] * (positions[f, a] - targets[k]))
        np.testing.assert_allclose(r1[block], unit, rtol=0, atol=KERNEL_TOL)
        np.testing.assert_allclose(A1[block], jacobians[f, a], rtol=0, atol=KERNEL_TOL)
        error = positions[f, a] - targets[k]
        expected_r = c * dt * (velocities[k] - gains[k] * error)
        np.testing.assert_allclose(E[block], error, rtol=0, atol=KERNEL_TOL)
        np.testing.assert_allclose(r[block], expected_r, rtol=0, atol=KERNEL_TOL)
        np.testing.assert_allclose(A[block], c[:, None] * jacobians[f, a], rtol=0, atol=KERNEL_TOL)
    assert A[0, 0] == 7.0 and r[0] == 7.0 and E[0] == 7.0  # rows not named are left alone


# -- sites, points at an offset, free and ball joints -----------------------------------

FLOATING = Path(__file__).parent / "models" / "floating_leg.xml"


def _floating_configuration(model, rng):
    """qpos0 moved by a random tangent vector, hinges and slides within their limits."""
    q = model.qpos0.copy()
    mujoco.mj_integratePos(model, q, rng.normal(size=model.nv), 1.0)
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


FLOATING_CASES = [
    ("toe", None, None),  # a site, below the free, ball, hinge and slide joints
    ("toe", "hand", None),  # a site in another site: the free joint moves both
    ("calf", "imu", [0.0, 0.03, -0.1]),  # a point at an offset in a body, in a site
    ("hand", "thigh", [0.05, 0.0, 0.0]),  # the reference turns with the ball joint
    ("base", None, None),  # the floating base itself
]


@pytest.mark.parametrize(("frame", "relative_to", "offset"), FLOATING_CASES)
def test_point_task_on_sites_and_free_base_chains_matches_finite_differences(
    rng, frame, relative_to, offset
):
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    task = PointTask(frame, relative_to=relative_to, offset=offset, gain=5.0)
    task.set_target(rng.uniform(-0.3, 0.3, 3))
    configuration = mink.Configuration(model)
    for _ in range(5):
        q = _floating_configuration(model, rng)
        configuration.update(q)
        jac = task.compute_jacobian(configuration)
        assert jac.shape == (3, model.nv)
        fd = tangent_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(jac, fd, atol=JACOBIAN_TOL, rtol=0)


def test_point_task_on_a_site_places_the_site(rng):
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    data = configuration.data
    toe, hand = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("toe", "hand"))
    task = PointTask("toe", relative_to="hand", offset=[0.0, 0.0, 0.02])
    R_hand, R_toe = data.site_xmat[hand].reshape(3, 3), data.site_xmat[toe].reshape(3, 3)
    point = data.site_xpos[toe] + R_toe @ [0.0, 0.0, 0.02]  # the offset is in the site's axes
    expected = R_hand.T @ (point - data.site_xpos[hand])
    np.testing.assert_allclose(task.position(configuration), expected, atol=1e-14, rtol=0)
    task.set_target(np.zeros(3))
    np.testing.assert_allclose(task.compute_error(configuration), expected, atol=1e-14, rtol=0)


def test_point_tasks_on_free_joints_are_on_the_compiled_path():
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    task = PointTask("toe", relative_to="hand")
    task.set_target(np.zeros(3))
    stack = TaskStack([[task]], model)
    assert stack.frames.batch is not None and stack.frames.batch.compiled
    assert not stack.needs_com


def test_point_task_steps_a_free_base_inside_mink(rng):
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    q = _floating_configuration(model, rng)
    configuration = mink.Configuration(model, q)
    task = PointTask("toe", gain=20.0)
    start = task.position(configuration)
    goal = start + np.array([0.01, -0.005, 0.008])
    task.set_target(goal)
    task.set_dt(DT)
    velocity = mink.solve_ik(configuration, [task], DT, solver="daqp", damping=1e-10)
    configuration.integrate_inplace(velocity, DT)
    # One step of gain 20 at dt 0.01 removes 20 % of the error, to first order.
    after = np.linalg.norm(task.position(configuration) - goal)
    assert after == pytest.approx(0.8 * np.linalg.norm(start - goal), abs=1e-5)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_point_task_on_a_site_steps_a_free_base_in_both_modes(rng, mode):
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    robot = cq.Robot(model)
    q = _floating_configuration(model, rng)
    configuration = mink.Configuration(model, q)
    toe = PointTask("toe", relative_to="hand", gain=20.0)
    toe.set_target(toe.position(configuration) + [0.02, -0.01, 0.01])
    controller = cq.Controller(robot, [[toe], [cq.DampingTask(1e-3)]], mode=mode)
    start = np.linalg.norm(toe.compute_error(configuration))
    for _ in range(30):
        q, _ = controller.step(q, DT)
    configuration.update(q)
    # Gain 20 at dt 0.01: 0.8^30 ≈ 1e-3 of the error is left.
    assert np.linalg.norm(toe.compute_error(configuration)) < 2e-3 * start


def test_moving_dofs_include_the_references_own_chain(robot):
    # world_yaw_d in a foot: the foot's leg joints move it as seen from the foot.
    task = PointTask("world_yaw_d", relative_to="front_right_foot_link")
    names = [robot.joint_names[i] for i in task.moving_dofs(robot)]
    assert names == [
        "base_vert", "base_roll", "base_pitch",
        "front_right_shoulder", "front_right_leg", "front_right_foot",
    ]  # fmt: skip


def test_unknown_frame_names_the_bodies_and_sites():
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    configuration = mink.Configuration(model)
    task = PointTask("tow")
    task.set_target(np.zeros(3))
    with pytest.raises(cq.UnknownNameError, match=r"unknown frame 'tow'; did you mean 'toe'"):
        task.compute_error(configuration)


@pytest.mark.parametrize("offset", [[0.0, 1.0], [np.nan, 0.0, 0.0], "up"])
def test_bad_offsets_are_refused_naming_them(offset):
    with pytest.raises(cq.TaskDefinitionError, match=r"PointTask\('toe'\): offset must be 3"):
        PointTask("toe", offset=offset)


# -- live parameters: every setter reaches the stack's rows -------------------------------

LIVE_TOL = 1e-15  # the same formula on the same numbers: exact up to round-off


def test_every_setter_reaches_a_stack_built_before_it(robot):
    # A stack keeps each task's live parameters as one tuple per step: retuning the
    # gain, the cost, the target or its velocity between steps must reach the rows, as
    # the task's own evaluation (its rows alone) says.
    q = bent_configuration(robot)
    toe = PointTask("front_right_toe_link", relative_to="world_yaw_d", axes="xz", gain=20.0)
    posture = PostureTask({"front_right_foot": -1.0, "front_right_leg": 0.5}, gain=10.0)
    stack = TaskStack([[toe], [posture]], robot.mj_model)
    configuration = mink.Configuration(robot.mj_model)
    configuration.update(q)
    toe.set_target([0.1, 0.0, -0.2])

    def agrees():
        A, r = stack.evaluate(configuration, DT)
        for task, rows in zip((toe, posture), stack.task_slices):
            A_alone, r_alone = task.rows(configuration, DT)
            np.testing.assert_allclose(A[rows], A_alone, rtol=0, atol=LIVE_TOL)
            np.testing.assert_allclose(r[rows], r_alone, rtol=0, atol=LIVE_TOL)
        return r.copy()

    seen = [agrees()]
    changes = [
        lambda: toe.set_target([0.2, 0.0, -0.1], [0.5, 0.0, 0.1]),
        lambda: setattr(toe, "gain", 5.0),
        lambda: setattr(toe, "cost", [2.0, 0.5]),
        lambda: setattr(toe, "target_position", [0.0, -0.3]),
        lambda: setattr(toe, "target_velocity", [0.0, 1.0]),
        lambda: posture.set_target({"front_right_leg": 0.8}),
        lambda: setattr(posture, "gain", 3.0),
        lambda: setattr(posture, "cost", [1.0, 4.0]),
        lambda: setattr(posture, "target_velocity", [0.2, -0.2]),
    ]
    for change in changes:
        change()
        seen.append(agrees())
        assert not np.array_equal(seen[-1], seen[-2])  # the change did reach the rows


@pytest.mark.parametrize(("axes", "full"), [("xyz", True), ("xz", True), ("xz", False)])
def test_targets_over_a_run_set_what_set_target_sets(axes, full, rng):
    columns = 3 if full else len(axes)
    positions, velocities = rng.normal(size=(6, columns)), rng.normal(size=(6, columns))
    by_call, by_table = (
        PointTask("front_right_toe_link", axes=axes),
        PointTask("front_right_toe_link", axes=axes),
    )
    targets = by_table.targets_over(positions, velocities)
    for k in range(1, 6):
        by_call.set_target(positions[k - 1], velocities[k])
        targets.set(k - 1, k)
        # Bit for bit, and the same live parameters a stack reads.
        np.testing.assert_array_equal(by_table.target_position, by_call.target_position)
        np.testing.assert_array_equal(by_table.target_velocity, by_call.target_velocity)
        for a, b in zip(by_table.live_parameters(), by_call.live_parameters()):
            np.testing.assert_array_equal(a, b)
    # The task's arrays are its own: changing them leaves the table as it was.
    by_table.target_position[0] = 99.0
    assert targets.positions[4, 0] != 99.0


def test_targets_over_without_velocities_are_still():
    task = PointTask("front_right_toe_link", axes="xz")
    task.targets_over(np.ones((3, 3))).set(2)
    np.testing.assert_array_equal(task.target_velocity, [0.0, 0.0])
    np.testing.assert_array_equal(task.target_position, [1.0, 1.0])


@pytest.mark.parametrize(
    ("positions", "velocities", "match"),
    [
        (np.ones((4, 2)), None, r"3 columns \(axes 'xyz'\) or 3"),
        (np.ones(3), np.ones((2, 3)), "2 target velocities for 1 target positions"),
        (np.array([[0.0, 0.0, 0.0], [0.0, math.nan, 0.0]]), None, "sample 1 is"),
        (np.ones((2, 3)), np.array([[0.0, 0.0, 0.0], [math.inf, 0, 0]]), "sample 1 is"),
        # The first bad sample of several, beyond the bound though finite.
        (
            np.array([[0.0] * 3, [0.0] * 3, [0, 0, 2e150], [0.0] * 3, [math.nan] * 3]),
            None,
            "sample 2 is",
        ),
        ([["a", "b", "c"]], None, "not bools or text"),
    ],
)
def test_targets_over_refuse_bad_tables_naming_the_sample(positions, velocities, match):
    task = PointTask("front_right_toe_link")
    with pytest.raises(cq.InvalidInputError, match=match):
        task.targets_over(positions, velocities)


def test_targets_over_refuse_a_sample_they_do_not_have():
    targets = PointTask("front_right_toe_link").targets_over(np.zeros((3, 3)))
    for position, velocity in ((3, None), (-1, None), (0, 3)):
        with pytest.raises(cq.InvalidInputError, match=r"known at 3 samples \(0 … 2\)"):
            targets.set(position, velocity)


def test_targets_set_together_are_those_each_table_sets(rng):
    from chester_qp.tasks.point import PointTargets

    axes = ["xyz", "xz", "y"]
    alone = [PointTask("front_right_toe_link", axes=a) for a in axes]
    grouped = [PointTask("front_right_toe_link", axes=a) for a in axes]
    tables = [(rng.normal(size=(5, 3)), rng.normal(size=(5, 3))) for _ in axes]
    singles = [t.targets_over(p, v) for t, (p, v) in zip(alone, tables)]
    set_all = PointTargets.together([t.targets_over(p, v) for t, (p, v) in zip(grouped, tables)])
    for k in range(1, 5):
        for single in singles:
            single.set(k - 1, k)
        set_all(k - 1, k)
        for a, b in zip(alone, grouped):
            for x, y in zip(a.live_parameters(), b.live_parameters()):
                assert np.asarray(x).tobytes() == np.asarray(y).tobytes()
    # Each task's arrays are its own, as set gives them.
    grouped[0].target_position[0] = 99.0
    assert 99.0 not in tables[0][0]


def test_targets_set_together_refuse_a_sample_of_the_shortest_table_before_any_is_set():
    from chester_qp.tasks.point import PointTargets

    long, short = PointTask("front_right_toe_link"), PointTask("front_left_toe_link")
    set_all = PointTargets.together(
        [long.targets_over(np.zeros((5, 3))), short.targets_over(np.ones((3, 3)))]
    )
    before = long.target_position
    with pytest.raises(cq.InvalidInputError, match=r"known at 3 samples \(0 … 2\)"):
        set_all(3, 3)
    assert long.target_position is before  # untouched
    set_all(2, 2)
    np.testing.assert_array_equal(short.target_position, [1.0, 1.0, 1.0])


def test_targets_set_together_without_copies_give_the_tables_rows(rng):
    from chester_qp.tasks.point import PointTargets

    copied, viewed = PointTask("front_right_toe_link"), PointTask("front_right_toe_link")
    positions, velocities = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    by_copy = PointTargets.together([copied.targets_over(positions, velocities)])
    table = viewed.targets_over(positions, velocities)
    by_row = PointTargets.together([table], copies=False)
    by_copy(1, 2)
    by_row(1, 2)
    for a, b in zip(copied.live_parameters(), viewed.live_parameters()):
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    assert np.shares_memory(viewed.target_position, table.positions)
    assert not np.shares_memory(copied.target_position, table.positions)
    with pytest.raises(cq.InvalidInputError, match=r"known at 4 samples"):
        by_row(0, 4)


def test_targets_set_in_place_are_those_each_table_sets(rng):
    from chester_qp.tasks.point import PointTargets

    axes = ["xyz", "xz", "y"]
    alone = [PointTask("front_right_toe_link", axes=a) for a in axes]
    grouped = [PointTask("front_right_toe_link", axes=a) for a in axes]
    tables = [(rng.normal(size=(5, 3)), rng.normal(size=(5, 3))) for _ in axes]
    singles = [t.targets_over(p, v) for t, (p, v) in zip(alone, tables)]
    set_all = PointTargets.in_place([t.targets_over(p, v) for t, (p, v) in zip(grouped, tables)])
    first = [t.target_position for t in grouped]
    for k in range(1, 5):
        for single in singles:
            single.set(k - 1, k)
        set_all(k - 1, k)
        for a, b in zip(alone, grouped):
            for x, y in zip(a.live_parameters(), b.live_parameters()):
                assert np.asarray(x).tobytes() == np.asarray(y).tobytes()
    # Written in place: the same arrays at every call, none of them a table's.
    assert all(t.target_position is f for t, f in zip(grouped, first))
    assert not np.shares_memory(grouped[0].target_position, tables[0][0])
    with pytest.raises(cq.InvalidInputError, match=r"known at 5 samples"):
        set_all(0, 5)
    # A target set by the task's setter is its own: the next call leaves it alone.
    grouped[1].set_target([1.0, 2.0, 3.0])
    set_all(0, 1)
    np.testing.assert_array_equal(grouped[1].target_position, [1.0, 3.0])


def test_targets_over_keep_the_tables_numbers_on_the_tasks_axes(rng):
    table = rng.normal(size=(6, 3))
    targets = PointTask("front_right_toe_link", axes="xz").targets_over(table, table[::-1])
    assert targets.positions.flags.c_contiguous
    assert targets.positions.tobytes() == np.ascontiguousarray(table[:, [0, 2]]).tobytes()
    assert targets.velocities.tobytes() == np.ascontiguousarray(table[::-1, [0, 2]]).tobytes()
    table[:] = 0.0  # new arrays: the caller's table is its own
    assert np.any(targets.positions != 0.0)
