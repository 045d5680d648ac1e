"""FrameTask: its error and Jacobian against central differences in the tangent space
(free, ball, hinge and slide joints, sites), against mink's own FrameTask, its SO(3)
kernels and its rows kernel against their docstrings, the feedforward of both
velocities, the checks of its inputs, and steps in hqp, weighted and mink.solve_ik."""

from pathlib import Path

import mink
import mujoco
import numpy as np
import pytest
from conftest import FD_STEP, JACOBIAN_TOL, bent_configuration, random_configuration
from scipy.spatial.transform import Rotation

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks.frame import (
    FrameRows,
    frame_rows,
    frame_target,
    is_rotation,
    right_jacobian_inverse,
    rotation_target,
    so3_log,
)

FLOATING = Path(__file__).parent / "models" / "floating_leg.xml"
DT = 0.01
MINK_TOL = 1e-9  # the same rows, computed by two codes: round-off of values of order 1
KERNEL_TOL = 1e-12  # a few ulps of values of order 1


def _floating():
    return mujoco.MjModel.from_xml_path(str(FLOATING))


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


def _turned(R, rng, largest):
    """``R`` turned about a random axis by a random angle up to ``largest``."""
    axis = rng.normal(size=3)
    angle = rng.uniform(0.0, largest)
    return R @ Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()


def _target_near(task, configuration, rng, largest=2.5):
    """A target a few cm and up to ``largest`` rad away from the frame's pose (the
    orientation error stays away from π, where its logarithm jumps)."""
    p, R = task.pose(configuration)
    task.set_target(p + rng.uniform(-0.05, 0.05, 3), _turned(R, rng, largest))


# -- the error's Jacobian ----------------------------------------------------------------

FLOATING_CASES = [
    ("toe", None, "xyz", "xyz"),  # a site below the free, ball, hinge and slide joints
    ("toe", "hand", "xyz", "xyz"),  # in another site: the free joint moves both
    ("calf", "imu", "xz", "y"),  # a body in a site, some axes of each
    ("hand", "thigh", "", "xyz"),  # orientation only; the reference turns with the ball
    ("base", None, "xyz", ""),  # position only, the floating base itself
    ("thigh", "base", "y", "xz"),  # the ball joint alone
]


@pytest.mark.parametrize(("frame", "relative_to", "axes", "orientation_axes"), FLOATING_CASES)
def test_jacobian_matches_finite_differences_on_every_joint_type(
    rng, frame, relative_to, axes, orientation_axes
):
    model = _floating()
    task = cq.FrameTask(frame, relative_to, axes=axes, orientation_axes=orientation_axes, gain=3)
    configuration = mink.Configuration(model)
    for _ in range(5):
        q = _floating_configuration(model, rng)
        configuration.update(q)
        _target_near(task, configuration, rng)
        jac = task.compute_jacobian(configuration)
        assert jac.shape == (len(axes) + len(orientation_axes), model.nv)
        fd = tangent_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(jac, fd, atol=JACOBIAN_TOL, rtol=0)


@pytest.mark.parametrize(
    ("frame", "relative_to"),
    [("front_right_toe_link", "world_yaw_d"), ("base_link", None), ("board", "base_link")],
)
def test_jacobian_matches_finite_differences_on_chester(robot, rng, frame, relative_to):
    task = cq.FrameTask(frame, relative_to, gain=5.0)
    configuration = mink.Configuration(robot.mj_model)
    for _ in range(5):
        q = random_configuration(robot, rng)
        configuration.update(q)
        _target_near(task, configuration, rng)
        fd = tangent_difference_jacobian(task, configuration, q)
        np.testing.assert_allclose(
            task.compute_jacobian(configuration), fd, atol=JACOBIAN_TOL, rtol=0
        )


def test_error_is_the_position_in_the_reference_and_the_log_of_rd_transpose_r(rng):
    model = _floating()
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    data = configuration.data
    toe, imu = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("toe", "imu"))
    R_imu, R_toe = data.site_xmat[imu].reshape(3, 3), data.site_xmat[toe].reshape(3, 3)
    p = R_imu.T @ (data.site_xpos[toe] - data.site_xpos[imu])
    R = R_imu.T @ R_toe
    p_d, R_d = rng.normal(size=3), Rotation.random(random_state=4).as_matrix()
    task = cq.FrameTask("toe", relative_to="imu")
    task.set_target(p_d, R_d)
    expected = np.concatenate([p - p_d, Rotation.from_matrix(R_d.T @ R).as_rotvec()])
    np.testing.assert_allclose(task.compute_error(configuration), expected, atol=1e-12, rtol=0)


# -- mink's FrameTask --------------------------------------------------------------------


def _mink_frame_task(name, kind, target, position_cost=1.0, orientation_cost=1.0, gain=1.0):
    task = mink.FrameTask(name, kind, position_cost, orientation_cost, gain=gain)
    p, R = target
    task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), p))
    return task


@pytest.mark.parametrize(("frame", "kind"), [("toe", "site"), ("calf", "body"), ("imu", "site")])
def test_orientation_rows_are_minks_with_the_opposite_sign(rng, frame, kind):
    """mink's rotational error is log(Rᵀ R_d) and its Jacobian that error's: both are
    the negatives of this task's (whose error is log(R_dᵀ R), like a point task's
    p − p_d). Same least-squares term, same step."""
    model = _floating()
    configuration = mink.Configuration(model)
    ours = cq.FrameTask(frame, axes="", orientation_axes="xyz")
    for _ in range(10):
        configuration.update(_floating_configuration(model, rng, scale=2.0))
        p, R = ours.pose(configuration)
        target = (p, _turned(R, rng, 3.0))
        ours.set_target(orientation=target[1])
        theirs = _mink_frame_task(frame, kind, target)
        np.testing.assert_allclose(
            ours.compute_error(configuration),
            -theirs.compute_error(configuration)[3:],
            atol=MINK_TOL,
            rtol=0,
        )
        np.testing.assert_allclose(
            ours.compute_jacobian(configuration),
            -theirs.compute_jacobian(configuration)[3:],
            atol=MINK_TOL,
            rtol=0,
        )


def test_orientation_objective_equals_minks(rng):
    """The QP objective (H, c) of an orientation task equals mink's with the same cost
    and with mink's gain α = λ Δt (its fraction of the error per step)."""
    model = _floating()
    configuration = mink.Configuration(model)
    cost, gain = np.array([2.0, 0.5, 1.0]), 30.0
    ours = cq.FrameTask("toe", axes="", orientation_axes="xyz", gain=gain, cost=cost)
    ours.set_dt(DT)
    for _ in range(5):
        configuration.update(_floating_configuration(model, rng, scale=2.0))
        p, R = ours.pose(configuration)
        target = (p, _turned(R, rng, 3.0))
        ours.set_target(orientation=target[1])
        theirs = _mink_frame_task("toe", "site", target, 0.0, cost, gain=gain * DT)
        H, c = ours.compute_qp_objective(configuration)
        H_mink, c_mink = theirs.compute_qp_objective(configuration)
        np.testing.assert_allclose(H, H_mink, atol=MINK_TOL, rtol=0)
        np.testing.assert_allclose(c, c_mink, atol=MINK_TOL, rtol=0)


@pytest.mark.parametrize(("frame", "kind"), [("toe", "site"), ("shin", "body")])
def test_position_rows_are_minks_where_the_two_coincide(rng, frame, kind):
    """mink's position error is the translation of log(T⁻¹ T_d), in the frame's own
    axes; this task's is p − p_d in the reference (here the world). With the target
    orientation equal to the frame's, mink's is exactly −Rᵀ(p − p_d); its Jacobian is
    then −Rᵀ ∂p/∂q where the position is on target too (elsewhere, mink's includes a
    term of the SE(3) logarithm's coupling, ½[Rᵀ(p − p_d)]× J_ω)."""
    model = _floating()
    configuration = mink.Configuration(model)
    ours = cq.FrameTask(frame, orientation_axes="")
    for _ in range(10):
        configuration.update(_floating_configuration(model, rng, scale=2.0))
        p, R = ours.pose(configuration)
        p_d = p + rng.uniform(-0.1, 0.1, 3)
        ours.set_target(p_d)
        theirs = _mink_frame_task(frame, kind, (p_d, R))
        np.testing.assert_allclose(
            -R.T @ ours.compute_error(configuration),
            theirs.compute_error(configuration)[:3],
            atol=MINK_TOL,
            rtol=0,
        )
        ours.set_target(p)
        theirs = _mink_frame_task(frame, kind, (p, R))
        np.testing.assert_allclose(
            -R.T @ ours.compute_jacobian(configuration),
            theirs.compute_jacobian(configuration)[:3],
            atol=MINK_TOL,
            rtol=0,
        )


def test_orientation_rows_are_minks_on_chester(robot, rng):
    configuration = mink.Configuration(robot.mj_model)
    ours = cq.FrameTask("front_left_toe_link", axes="", orientation_axes="xyz")
    for _ in range(5):
        configuration.update(random_configuration(robot, rng))
        p, R = ours.pose(configuration)
        target = (p, _turned(R, rng, 3.0))
        ours.set_target(orientation=target[1])
        theirs = _mink_frame_task("front_left_toe_link", "body", target)
        np.testing.assert_allclose(
            ours.compute_jacobian(configuration),
            -theirs.compute_jacobian(configuration)[3:],
            atol=MINK_TOL,
            rtol=0,
        )


# -- the feedforward ---------------------------------------------------------------------


def test_feedforward_is_the_errors_rate_from_the_targets_motion(rng):
    """With λ = 0 the wanted change is −Δt ∂e/∂t, the error's rate while the target
    moves at (v_d, ω_d) and q stands still: S v_d for the position, J_r⁻¹ Rᵀ ω_d for
    the orientation (exactly, at any error)."""
    model = _floating()
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    task = cq.FrameTask("toe", relative_to="hand", axes="xz", orientation_axes="xyz", gain=0.0)
    p, R = task.pose(configuration)
    p_d, R_d = p + [0.05, -0.02, 0.03], _turned(R, rng, 2.5)
    v, w = rng.normal(size=3), rng.normal(size=3)
    task.set_target(p_d, R_d, velocity=v, angular_velocity=w)
    _, wanted = task.rows(configuration, DT)

    def error_at(t):
        moved = Rotation.from_rotvec(t * w).as_matrix() @ R_d  # Ṙ_d = [ω_d]× R_d
        task.set_target(p_d + t * v, moved)
        return task.compute_error(configuration)

    h = 1e-6
    rate = (error_at(h) - error_at(-h)) / (2 * h)
    np.testing.assert_allclose(wanted, -DT * rate, atol=1e-9, rtol=0)
    np.testing.assert_allclose(wanted[:2], DT * v[[0, 2]], atol=1e-15, rtol=0)


def test_rows_are_the_feedforward_plus_feedback_change(rng):
    model = _floating()
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    cost = np.array([2.0, 0.5, 1.0, 3.0])
    task = cq.FrameTask("toe", axes="xy", orientation_axes="yz", gain=20.0, cost=cost)
    _target_near(task, configuration, rng)
    e = task.compute_error(configuration)
    J = task.compute_jacobian(configuration)
    jac, wanted = task.rows(configuration, DT)
    np.testing.assert_allclose(jac, cost[:, None] * J, atol=1e-15, rtol=0)
    np.testing.assert_allclose(wanted, cost * DT * (-20.0 * e), atol=1e-15, rtol=0)


# -- the SO(3) kernels -------------------------------------------------------------------


ANGLES = [0.0, 1e-12, 1e-7, 1e-3, 0.3, 1.5, np.pi / 2, 2.0, 3.0, np.pi - 1e-6, np.pi - 1e-9]


@pytest.mark.parametrize("angle", ANGLES)
def test_so3_log_is_the_rotation_vector(rng, angle):
    for _ in range(10):
        axis = rng.normal(size=3)
        expected = angle * axis / np.linalg.norm(axis)
        R = Rotation.from_rotvec(expected).as_matrix()
        out = np.empty(3)
        so3_log(R, out)
        # Near π the axis is recovered from R to about ε/(π − θ): check through exp too.
        np.testing.assert_allclose(Rotation.from_rotvec(out).as_matrix(), R, atol=KERNEL_TOL)
        assert np.linalg.norm(out) <= np.pi + 1e-15
        if angle < np.pi - 1e-3:
            np.testing.assert_allclose(out, expected, atol=KERNEL_TOL, rtol=0)


def test_so3_log_of_a_half_turn():
    for axis in np.eye(3):
        out = np.empty(3)
        so3_log(Rotation.from_rotvec(np.pi * axis).as_matrix(), out)
        np.testing.assert_allclose(np.abs(out), np.pi * axis, atol=KERNEL_TOL)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-3, 9e-3, 1.1e-2, 0.5, 2.0, 3.1])
def test_right_jacobian_inverse_is_the_logs_derivative(rng, angle):
    """log(exp(e) exp(h ω)) = e + h J_r⁻¹(e) ω + O(h²)."""
    axis = rng.normal(size=3)
    e = angle * axis / np.linalg.norm(axis)
    M = np.empty((3, 3))
    right_jacobian_inverse(e, M)
    E = Rotation.from_rotvec(e)
    h = 1e-6
    for w in np.eye(3):
        plus = (E * Rotation.from_rotvec(h * w)).as_rotvec()
        minus = (E * Rotation.from_rotvec(-h * w)).as_rotvec()
        np.testing.assert_allclose(M @ w, (plus - minus) / (2 * h), atol=1e-8)


def test_frame_rows_kernel(rng):
    """The kernel against its docstring, on made-up kinematics."""
    n_frames, nv = 2, 5
    pose = np.zeros((n_frames, 3, 4))
    for f in range(n_frames):
        pose[f, :, :3] = Rotation.random(random_state=f).as_matrix()
        pose[f, :, 3] = rng.normal(size=3)
    jacobian = rng.normal(size=(n_frames, 6, nv))
    layout = np.array([[1, 1], [0, 0]])  # task 0 on frame 1 (oriented), task 1 on frame 0
    positions = (rng.normal(size=1), rng.normal(size=2))
    rotations = (Rotation.random(random_state=7).as_matrix(), np.eye(3))
    velocities = (rng.normal(size=1), rng.normal(size=2))
    angular = (rng.normal(size=3), np.zeros(3))
    costs = (np.array([1.5, 2.0, 0.5]), np.array([3.0, 0.25]))
    gains = (7.0, 2.0)
    # task 0: position z, orientation x and z (rows 1-3); task 1: position x, y (rows 4-5)
    rows = np.array(
        [
            [0, 0, 2, 0, 0, 1],
            [0, 1, 0, 0, 1, 2],
            [0, 1, 2, 0, 2, 3],
            [1, 0, 0, 0, 0, 4],
            [1, 0, 1, 1, 1, 5],
        ]
    )
    A, r, E = np.full((6, nv), 7.0), np.full(6, 7.0), np.full(6, 7.0)
    parameters = tuple(zip(positions, rotations, velocities, angular, costs, gains))
    frame_rows(pose, jacobian, layout, rows, parameters, True, DT, A, r, E)
    R = pose[1, :, :3]
    e_R = Rotation.from_matrix(rotations[0].T @ R).as_rotvec()
    M = np.empty((3, 3))
    right_jacobian_inverse(e_R, M)
    M = M @ R.T
    c = costs[0]
    expected_e = [pose[1, 2, 3] - positions[0][0], e_R[0], e_R[2]]
    expected_r = [
        c[0] * DT * (velocities[0][0] - 7.0 * expected_e[0]),
        c[1] * DT * ((M @ angular[0])[0] - 7.0 * e_R[0]),
        c[2] * DT * ((M @ angular[0])[2] - 7.0 * e_R[2]),
    ]
    np.testing.assert_allclose(E[1:4], expected_e, atol=KERNEL_TOL, rtol=0)
    np.testing.assert_allclose(r[1:4], expected_r, atol=KERNEL_TOL, rtol=0)
    np.testing.assert_allclose(A[1], c[0] * jacobian[1, 2], atol=KERNEL_TOL, rtol=0)
    np.testing.assert_allclose(A[2:4], c[1:, None] * (M @ jacobian[1, 3:])[[0, 2]], atol=1e-12)
    error = pose[0, :2, 3] - positions[1]
    np.testing.assert_allclose(E[4:], error, atol=KERNEL_TOL, rtol=0)
    np.testing.assert_allclose(
        r[4:], costs[1] * DT * (velocities[1] - 2.0 * error), atol=KERNEL_TOL, rtol=0
    )
    np.testing.assert_allclose(A[4:], costs[1][:, None] * jacobian[0, :2], atol=KERNEL_TOL)
    assert A[0, 0] == 7.0 and r[0] == 7.0 and E[0] == 7.0  # rows not named are left alone


# -- targets and definitions -------------------------------------------------------------


def test_a_quaternion_target_is_the_same_as_its_matrix(rng):
    model = _floating()
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    R = Rotation.random(random_state=2)
    x, y, z, w = R.as_quat()
    by_matrix, by_quaternion = cq.FrameTask("toe"), cq.FrameTask("toe")
    by_matrix.set_target(np.zeros(3), R.as_matrix())
    by_quaternion.set_target(np.zeros(3), [w, x, y, z])
    np.testing.assert_allclose(by_quaternion.target_rotation, R.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(
        by_quaternion.compute_error(configuration),
        by_matrix.compute_error(configuration),
        atol=1e-14,
    )


@pytest.mark.parametrize(
    ("orientation", "match"),
    [
        (np.diag([1.0, 1.0, 1.0 + 1e-6]), r"orthonormal.*1e-9"),
        (np.diag([1.0, 1.0, -1.0]), r"determinant 1.*reflection"),
        ([1.0, 0.0, 0.0, 1e-4], r"quaternion.*norm 1"),
        ([0.0, 0.0, 0.0, 0.0], r"quaternion.*norm 1"),
        (np.eye(2), r"3x3 rotation matrix or a unit quaternion \(w, x, y, z\).*shape \(2, 2\)"),
        ([1.0, np.nan, 0.0, 0.0], r"finite"),
        ("up", r"3x3 rotation matrix or a unit quaternion"),
    ],
)
def test_bad_orientations_are_refused_naming_the_problem(orientation, match):
    task = cq.FrameTask("toe", name="foot")
    with pytest.raises(cq.InvalidInputError, match=r"foot: target orientation.*" + match):
        task.set_target(np.zeros(3), orientation)
    assert task.target_position is None and task.target_rotation is None  # nothing half-set


def test_rotation_target_takes_what_is_within_the_tolerance():
    nearly = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix() * (1 + 1e-10)
    np.testing.assert_array_equal(rotation_target(nearly, "R"), nearly)
    q = np.array([0.5, 0.5, 0.5, 0.5]) * (1 + 5e-10)
    R = rotation_target(q, "q")
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)  # normalised


def test_set_target_keeps_the_part_not_given():
    task = cq.FrameTask("toe")
    assert task.missing_target() == "set_target(position=..., orientation=...) was never called"
    task.set_target(position=[0.1, 0.2, 0.3], velocity=[1.0, 0.0, 0.0])
    assert task.missing_target() == "set_target(orientation=...) was never called"
    task.set_target(orientation=np.eye(3), angular_velocity=[0.0, 0.0, 2.0])
    assert task.missing_target() is None
    np.testing.assert_array_equal(task.target_position, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(task.target_velocity, [1.0, 0.0, 0.0])  # kept
    task.set_target(position=[0.0, 0.0, 0.0])  # a still position target
    np.testing.assert_array_equal(task.target_velocity, 0.0)
    np.testing.assert_array_equal(task.target_angular_velocity, [0.0, 0.0, 2.0])


def test_a_task_needs_only_the_targets_of_its_rows():
    assert cq.FrameTask("toe", axes="").missing_target() == (
        "set_target(orientation=...) was never called"
    )
    assert cq.FrameTask("toe", orientation_axes="").missing_target() == (
        "set_target(position=...) was never called"
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "needs a position, an orientation or both"),
        ({"velocity": [1.0, 0.0, 0.0], "orientation": np.eye(3)}, "velocity is given with"),
        ({"position": np.zeros(3), "angular_velocity": np.zeros(3)}, "angular velocity is"),
        ({"position": [0.0, 0.0]}, r"target position must have 3 values \(axes 'xyz'\) or 3"),
        ({"position": np.zeros(3), "velocity": [np.inf, 0, 0]}, "target velocity must be finite"),
        ({"orientation": np.eye(3), "angular_velocity": [1.0]}, "angular velocity must have 3"),
    ],
)
def test_bad_set_target_calls_are_refused(kwargs, match):
    with pytest.raises(cq.InvalidInputError, match=match):
        cq.FrameTask("toe").set_target(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"axes": "", "orientation_axes": ""}, "both empty"),
        ({"axes": "zx"}, r"axes must be a subset of 'xyz' in that order.*'zx'"),
        ({"orientation_axes": "w"}, r"orientation_axes must be a subset.*'w'"),
        ({"cost": [1.0, 2.0]}, "cost"),
        ({"cost": [1.0, 2.0], "orientation_cost": 1.0}, "cost"),
        ({"orientation_cost": -1.0}, "orientation_cost"),
        ({"gain": -1.0}, "gain"),
    ],
)
def test_bad_definitions_are_refused_naming_them(kwargs, match):
    with pytest.raises(cq.TaskDefinitionError, match=match):
        cq.FrameTask("toe", **kwargs)


def test_costs_of_position_and_orientation_rows():
    assert cq.FrameTask("toe", cost=2.0).cost.tolist() == [2.0] * 6
    task = cq.FrameTask("toe", axes="xz", orientation_axes="y", cost=[1, 2], orientation_cost=5)
    assert task.cost.tolist() == [1.0, 2.0, 5.0]
    task = cq.FrameTask("toe", axes="x", orientation_axes="yz", cost=[1, 2, 3])
    assert task.cost.tolist() == [1.0, 2.0, 3.0]
    assert cq.FrameTask("front_right_toe_link").name == "front_right_toe"


# -- stepping ----------------------------------------------------------------------------


def test_frame_tasks_are_on_the_compiled_path():
    model = _floating()
    task = cq.FrameTask("toe", relative_to="hand")
    task.set_target(np.zeros(3), np.eye(3))
    stack = TaskStack([[task]], model)
    assert any(isinstance(g, FrameRows) for g in stack.groups)
    assert not stack.needs_com


def test_a_step_inside_mink_closes_a_fifth_of_the_error_on_a_floating_base(rng):
    model = _floating()
    configuration = mink.Configuration(model, _floating_configuration(model, rng))
    task = cq.FrameTask("toe", gain=20.0)
    _target_near(task, configuration, rng, largest=0.05)
    task.set_dt(DT)
    before = task.compute_error(configuration)
    velocity = mink.solve_ik(configuration, [task], DT, solver="daqp", damping=1e-10)
    configuration.integrate_inplace(velocity, DT)
    # One step of gain 20 at dt 0.01: 80 % of the error is left, to first order.
    np.testing.assert_allclose(task.compute_error(configuration), 0.8 * before, atol=2e-4)


def _base_pose_stack(robot, q):
    """The base's pose in the world (level 0, 6 rows on the 7 world and base joints), the
    centre of mass over the feet (level 1) and the smallest step (level 2)."""
    configuration = mink.Configuration(robot.mj_model, q)
    base = cq.FrameTask("base_link", gain=20.0)
    p, R = base.pose(configuration)
    base.set_target(
        p + [0.01, -0.01, 0.01],
        R @ Rotation.from_rotvec([0.02, -0.03, 0.05]).as_matrix(),
        velocity=[0.05, 0.0, 0.0],
        angular_velocity=[0.0, 0.0, 0.1],
    )
    com = cq.ComTask(axes="xy", gain=10.0)
    com.set_target(com.position(configuration) + [0.005, 0.0, 0.0])
    damping = cq.DampingTask(cost=1e-2)
    return [[base], [com], [damping]]


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_steps_on_chester_close_the_pose_error(robot, mode):
    q = bent_configuration(robot)
    levels = _base_pose_stack(robot, q)
    base = levels[0][0]
    base.set_target(base.target_position, base.target_rotation)  # still, to converge
    controller = cq.Controller(robot, levels, [cq.JointLimits()], mode=mode)
    configuration = mink.Configuration(robot.mj_model, q)
    start = np.linalg.norm(base.compute_error(configuration))
    for _ in range(30):
        q, info = controller.step(q, DT)
    configuration.update(q)
    # Level 0 reaches its goal at 20/s: 0.8^30 ≈ 1e-3 of the error is left.
    assert np.linalg.norm(base.compute_error(configuration)) < 2e-3 * start
    assert np.all(np.isfinite(list(info.task_residuals.values())))


def test_weighted_step_equals_mink_solve_ik(robot):
    q = bent_configuration(robot)
    levels = _base_pose_stack(robot, q)
    tasks = [t for level in levels for t in level]
    controller = cq.Controller(
        robot, levels, [cq.JointLimits()], mode="weighted", level_weights=[1, 1, 1], damping=1e-6
    )
    q_next, _ = controller.step(q, DT)
    for task in tasks:
        task.set_dt(DT)
    velocity = mink.solve_ik(
        mink.Configuration(robot.mj_model, q),
        tasks,
        DT,
        solver="daqp",
        damping=1e-6,
        limits=[mink.ConfigurationLimit(robot.mj_model, gain=1.0)],
    )
    assert np.max(np.abs(q + velocity * DT - q_next)) <= MINK_TOL


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_steps_on_a_floating_base_in_both_modes(rng, mode):
    model = _floating()
    robot = cq.Robot(model)
    q = _floating_configuration(model, rng)
    configuration = mink.Configuration(model, q)
    toe = cq.FrameTask("toe", relative_to="hand", gain=20.0)
    _target_near(toe, configuration, rng, largest=0.1)
    com = cq.ComTask(gain=5.0)
    com.set_target(com.position(configuration) + [0.01, 0.0, 0.0])
    controller = cq.Controller(robot, [[toe], [com], [cq.DampingTask(1e-3)]], mode=mode)
    start = np.linalg.norm(toe.compute_error(configuration))
    for _ in range(30):
        q, _ = controller.step(q, DT)
    configuration.update(q)
    assert np.linalg.norm(toe.compute_error(configuration)) < 2e-3 * start


def test_weighted_step_equals_mink_solve_ik_on_a_floating_base(rng):
    model = _floating()
    robot = cq.Robot(model)
    q = _floating_configuration(model, rng)
    configuration = mink.Configuration(model, q)
    toe = cq.FrameTask("toe", relative_to="hand", gain=20.0, orientation_cost=0.5)
    _target_near(toe, configuration, rng, largest=0.1)
    com = cq.ComTask(gain=5.0, cost=0.3)
    com.set_target(com.position(configuration) + [0.01, 0.0, 0.0])
    tasks = [toe, com, cq.DampingTask(1e-2)]
    controller = cq.Controller(
        robot, [tasks[:2], tasks[2:]], mode="weighted", level_weights=[1, 1], damping=1e-6
    )
    q_next, _ = controller.step(q, DT)
    for task in tasks:
        task.set_dt(DT)
    velocity = mink.solve_ik(configuration, tasks, DT, solver="daqp", damping=1e-6)
    np.testing.assert_allclose(configuration.integrate(velocity, DT), q_next, atol=MINK_TOL, rtol=0)


def test_float_array_targets_set_what_lists_set_as_new_arrays():
    # The compiled path (float arrays) and the general one (lists) agree exactly, and
    # the task keeps its own copies: changing the caller's arrays changes no target.
    R = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    p, v, w = np.array([0.1, 0.2, 0.3]), np.array([1.0, 0.0, -1.0]), np.array([0.0, 2.0, 0.0])
    fast, slow = cq.FrameTask("toe", axes="xz"), cq.FrameTask("toe", axes="xz")
    fast.set_target(p, R, velocity=v, angular_velocity=w)
    slow.set_target(p.tolist(), R.tolist(), velocity=v.tolist(), angular_velocity=w.tolist())
    for name in ("target_position", "target_rotation", "target_velocity"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    np.testing.assert_array_equal(fast.target_angular_velocity, slow.target_angular_velocity)
    np.testing.assert_array_equal(fast.target_position, [0.1, 0.3])
    R[0, 0], w[1] = 5.0, 7.0
    assert fast.target_rotation[0, 0] != 5.0 and fast.target_angular_velocity[1] == 2.0


def test_frame_target_kernel_refuses_what_the_general_path_refuses():
    R = Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix()
    axes = np.array([0, 2])
    p, v, out, w = np.empty(2), np.empty(2), np.empty((3, 3)), np.empty(3)
    position, still = np.array([0.1, 0.2, 0.3]), np.zeros(0)
    assert frame_target(position, still, R, still, axes, p, v, out, w)
    np.testing.assert_array_equal(p, [0.1, 0.3])
    np.testing.assert_array_equal(v, [0.0, 0.0])
    np.testing.assert_array_equal(out, R)
    np.testing.assert_array_equal(w, np.zeros(3))
    assert frame_target(position, np.array([1.0, 2.0]), R, np.array([1.0, 2.0, 3.0]), axes,
                        p, v, out, w)  # fmt: skip
    np.testing.assert_array_equal(v, [1.0, 2.0])
    np.testing.assert_array_equal(w, [1.0, 2.0, 3.0])
    bad = [
        (np.array([np.nan, 0.0, 0.0]), still, R, still),
        (position, np.ones(4), R, still),
        (position, still, R, np.array([0.0, 1e151, 0.0])),
        (position, still, R, np.ones(2)),
        (position, still, R * (1 + 1e-6), still),
        (position, still, np.diag([1.0, 1.0, -1.0]), still),
    ]
    for given in bad:
        assert not frame_target(*given, axes, p, v, out, w)
        task = cq.FrameTask("toe", axes="xz")
        velocity = None if given[1].size == 0 else given[1]
        angular = None if given[3].size == 0 else given[3]
        with pytest.raises(cq.InvalidInputError, match="toe: target"):
            task.set_target(given[0], given[2], velocity=velocity, angular_velocity=angular)
        assert task.target_position is None  # a refused call sets nothing


def test_the_rows_read_the_targets_gain_and_cost_last_set():
    task = cq.FrameTask("toe", axes="xz", gain=3.0)
    R = Rotation.from_rotvec([0.1, 0.0, 0.2]).as_matrix()
    for given in (np.array([0.1, 0.2, 0.3]), [0.1, 0.2, 0.3]):  # compiled and general paths
        task.set_target(given, R, velocity=np.array([1.0, 2.0]))
        live = task.live_parameters()
        kept = (task.target_position, task.target_rotation, task.target_velocity,
                task.target_angular_velocity, task.cost)  # fmt: skip
        assert all(a is b for a, b in zip(live, kept)) and live[5] == 3.0
    task.gain, task.cost = 5.0, 2.0
    live = task.live_parameters()
    assert live[5] == 5.0 and live[4] is task.cost and live[0] is task.target_position


def test_is_rotation_holds_orthonormality_and_determinant_to_the_tolerance():
    R = Rotation.from_rotvec([0.4, 0.1, -0.7]).as_matrix()
    assert is_rotation(R, 1e-9)
    assert not is_rotation(R * (1 + 1e-6), 1e-9)
    assert not is_rotation(np.diag([1.0, 1.0, -1.0]), 1e-9)  # orthonormal, a reflection
    R[1, 2] = np.nan
    assert not is_rotation(R, 1e-9)
