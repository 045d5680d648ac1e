"""The Chester model: tables of the kinematic reference, two libraries agreeing,
Jacobians against finite differences, limits and names."""

import numpy as np
import pytest
from conftest import random_configuration

import chester_qp as cq

JOINTS = [
    "world_horiz", "world_vert", "world_y", "world_yaw", "base_vert", "base_roll",
    "base_pitch", "front_left_shoulder", "front_left_leg", "front_left_foot",
    "attach-board", "front_right_shoulder", "front_right_leg", "front_right_foot",
    "rear_left_shoulder", "rear_left_leg", "rear_left_foot", "rear_right_shoulder",
    "rear_right_leg", "rear_right_foot",
]  # fmt: skip

# Reference positions relative to world_yaw_d (the kinematic tables of Chester).
AT_ZERO = {
    "front_left_toe_link": (0.107, 0.0945, -0.239),
    "rear_left_toe_link": (-0.079, 0.0945, -0.239),
    "front_right_toe_link": (0.107, -0.0945, -0.239),
    "rear_right_toe_link": (-0.079, -0.0945, -0.239),
    "board": (0.107, 0.0845, -0.224),
}
POSE = {
    "base_vert": 0.125, "base_roll": 0.794, "base_pitch": 0.551,
    "front_left_shoulder": -0.301, "front_left_leg": -0.4, "front_left_foot": -0.039,
    "attach-board": -0.989, "front_right_shoulder": 0.352, "front_right_leg": 0.594,
    "front_right_foot": -0.064, "rear_left_shoulder": -0.216, "rear_left_leg": -0.443,
    "rear_left_foot": -0.72, "rear_right_shoulder": -0.06, "rear_right_leg": 0.009,
    "rear_right_foot": 0.107,
}  # fmt: skip
AT_POSE = {
    "front_left_toe_link": (0.020256, 0.139546, -0.140573),
    "rear_left_toe_link": (-0.009282, 0.132950, -0.004308),
    "front_right_toe_link": (-0.153942, 0.097435, 0.004704),
    "rear_right_toe_link": (-0.249694, 0.030179, 0.012814),
    "board": (0.023404, 0.126498, -0.128538),
}
LIMITS = {
    "world_horiz": (-10, 10), "world_vert": (-10, 10), "world_y": (-10, 10),
    "world_yaw": (-4, 4), "base_vert": (-0.5, 0.5), "base_roll": (-1.6, 1.6),
    "base_pitch": (-1.6, 1.6), "attach-board": (-3.0, 3.0),
}  # fmt: skip
for leg in ("front_left", "front_right", "rear_left", "rear_right"):
    LIMITS[f"{leg}_shoulder"] = (-0.548, 0.548)
    LIMITS[f"{leg}_leg"] = (-2.666, 1.548)
    LIMITS[f"{leg}_foot"] = (-2.59, 0.1) if leg.endswith("left") else (-2.59, 2.0)


def test_joint_names_follow_the_urdf_order(robot):
    assert robot.joint_names == JOINTS
    assert list(robot.pin_model.names)[1:] == JOINTS
    assert robot.mj_model.nq == robot.pin_model.nq == 20


def test_limits_equal_the_table(robot):
    expected_lower = np.array([LIMITS[j][0] for j in JOINTS])
    expected_upper = np.array([LIMITS[j][1] for j in JOINTS])
    np.testing.assert_array_equal(robot.lower, expected_lower)
    np.testing.assert_array_equal(robot.upper, expected_upper)


@pytest.mark.parametrize("backend", ["mujoco", "pinocchio"])
def test_reference_positions_at_zero(robot, backend):
    q = np.zeros(robot.nq)
    for frame, expected in AT_ZERO.items():
        p = robot.frame_position(q, frame, relative_to="world_yaw_d", backend=backend)
        np.testing.assert_allclose(p, expected, atol=1e-6, rtol=0, err_msg=frame)


@pytest.mark.parametrize("backend", ["mujoco", "pinocchio"])
def test_reference_positions_at_the_tabulated_pose(robot, backend):
    q = np.zeros(robot.nq)
    for joint, value in POSE.items():
        q[robot.joint_index(joint)] = value
    for frame, expected in AT_POSE.items():
        p = robot.frame_position(q, frame, relative_to="world_yaw_d", backend=backend)
        # The table gives 6 decimals: agreement to its rounding (5e-7) plus margin.
        np.testing.assert_allclose(p, expected, atol=1e-6, rtol=0, err_msg=frame)


def test_every_link_is_a_frame(robot):
    expected = {"world_yaw_d", "base_link", "board"}
    for leg in cq.Chester.LEGS:
        expected |= {f"{leg}_{part}_link" for part in ("shoulder", "leg", "foot", "toe")}
    assert expected <= set(robot.frame_names)


def test_mujoco_and_pinocchio_agree_on_every_frame(robot, rng):
    worst = 0.0
    for _ in range(200):
        q = random_configuration(robot, rng)
        for frame in robot.frame_names:
            a = robot.frame_position(q, frame, backend="mujoco")
            b = robot.frame_position(q, frame, backend="pinocchio")
            worst = max(worst, float(np.max(np.abs(a - b))))
    assert worst <= 1e-9


@pytest.mark.parametrize(
    ("frame", "relative_to"),
    [
        ("front_left_toe_link", "world_yaw_d"),
        ("rear_right_toe_link", "world_yaw_d"),
        ("board", "base_link"),
        ("front_right_toe_link", None),
        ("world_yaw_d", "rear_left_foot_link"),  # the reference moves with the leg
    ],
)
def test_relative_jacobian_matches_finite_differences(robot, rng, frame, relative_to):
    h = 1e-6
    for _ in range(20):
        q = random_configuration(robot, rng)
        jac = robot.frame_jacobian(q, frame, relative_to)
        fd = np.empty_like(jac)
        for i in range(robot.nq):
            dq = np.zeros(robot.nq)
            dq[i] = h
            plus = robot.frame_position(q + dq, frame, relative_to)
            minus = robot.frame_position(q - dq, frame, relative_to)
            fd[:, i] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(jac, fd, atol=1e-6, rtol=0)


def test_moving_joints_are_the_chain_between_two_frames(robot):
    chain = [
        robot.joint_names[i] for i in robot.moving_joints("front_left_toe_link", "world_yaw_d")
    ]
    assert chain == [
        "base_vert", "base_roll", "base_pitch",
        "front_left_shoulder", "front_left_leg", "front_left_foot",
    ]  # fmt: skip


def test_q_neutral_is_within_limits(robot):
    q = robot.q_neutral()
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


@pytest.mark.parametrize(
    "call",
    [
        lambda r: r.joint_index("front_left_sholder"),
        lambda r: r.frame_position(np.zeros(20), "front_left_toe"),
        lambda r: r.frame_position(np.zeros(20), "board", relative_to="world_yaw"),
        lambda r: r.frame_jacobian(np.zeros(20), "bord"),
    ],
)
def test_unknown_names_raise_chester_error_naming_the_input(robot, call):
    with pytest.raises(cq.ChesterError) as info:
        call(robot)
    assert isinstance(info.value, cq.UnknownNameError)
    assert repr(info.value.name) in str(info.value)
    assert "did you mean" in str(info.value)


def test_configuration_of_wrong_length_or_non_finite_is_refused(robot):
    with pytest.raises(cq.InvalidInputError, match=r"shape \(20,\)"):
        robot.frame_position(np.zeros(19), "board")
    q = np.zeros(20)
    q[3] = np.nan
    with pytest.raises(cq.InvalidInputError, match="world_yaw"):
        robot.frame_position(q, "board")


def test_unknown_kinematics_backend(robot):
    with pytest.raises(cq.UnknownNameError, match="mujoco, pinocchio"):
        robot.frame_position(np.zeros(20), "board", backend="rbdl")


def test_render_scene_has_floor_and_hidden_collision_shapes(robot):
    import mujoco

    m = robot.mj_model
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    colliding = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    assert colliding.sum() >= 4 * 4 + 3 + 1  # every leg part, the body parts, the board
    assert np.all(m.geom_group[colliding] == 3)


def test_chester_is_all_hinges_and_slides_with_q_equal_to_the_tangent_space(robot):
    assert robot.nq == robot.nv == 20
    np.testing.assert_array_equal(robot.dof_qpos, np.arange(20))
    np.testing.assert_array_equal(robot.dof_lower, robot.lower)
    np.testing.assert_array_equal(robot.dof_upper, robot.upper)
    np.testing.assert_array_equal(robot.q_neutral(), np.zeros(20))
    assert {robot.joint_type(j) for j in JOINTS} == {"hinge", "slide"}
    assert [robot.joint_index(j) for j in JOINTS] == list(range(20))
    assert robot.keyframe_names == []
    # Chester has no sites: its frames are its links.
    assert len(robot.frame_names) == robot.mj_model.nbody - 1
    q = np.linspace(-0.3, 0.3, 20)
    np.testing.assert_allclose(robot.integrate(q, np.full(20, 0.1)), q + 0.1, atol=1e-15)
    np.testing.assert_allclose(robot.difference(q, q + 0.1), np.full(20, 0.1), atol=1e-15)


def test_chester_pinocchio_joints_match_by_name(robot):
    assert robot.pin_error is None
    assert robot.pin_joint_map == {joint: joint for joint in JOINTS}
    q = np.linspace(-0.3, 0.3, 20)
    np.testing.assert_array_equal(robot.to_pinocchio(q), q)


def test_chester_render_additions_keep_the_floor_name_the_renderer_looks_for(robot):
    assert robot.added == {
        "floor": ["floor"],
        "texture": ["chester_qp_grid"],
        "material": ["chester_qp_floor"],
        "lights": ["chester_qp_sun", "chester_qp_fill"],
    }
    assert robot.floor_geom == robot.mj_model.geom("floor").id
    assert cq.Chester(floor_height=None).floor_geom is None
