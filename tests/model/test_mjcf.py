"""MJCF robots and scenes: q is MuJoCo's qpos, joints by name in MuJoCo's order (unnamed
ones too), limits per coordinate and per dof, keyframes, integration on quaternions,
sites as frames, and pinocchio agreeing through its own MJCF reader."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

import chester_qp as cq

MODELS = Path(__file__).parent / "models" / "mjcf"
TESTER = MODELS / "tester.xml"
SCENE = MODELS / "scene.xml"
HOME = [0.1, 0.2, 0.5, 0.6, 0, 0.8, 0, 0, 0.6, 0, 0.8, -0.5, 0.05, 0.2]


@pytest.fixture(scope="module")
def tester() -> cq.Robot:
    return cq.Robot(TESTER)


@pytest.fixture(scope="module")
def scene() -> cq.Robot:
    return cq.Robot(SCENE)


def random_q(robot: cq.Robot, rng: np.random.Generator) -> np.ndarray:
    """A configuration with random unit quaternions (and hinges beyond their limits)."""
    return robot.integrate(robot.q_neutral(), rng.uniform(-2.0, 2.0, robot.nv))


def test_joints_in_mujoco_order_with_unnamed_ones_named_by_id(tester):
    # Joint 2 is unnamed, and another joint already has the name "joint2".
    assert tester.joint_names == ["root", "shoulder", "joint2_1", "lift", "joint2"]
    assert (tester.nq, tester.nv) == (14, 12)
    assert [tester.joint_type(j) for j in tester.joint_names] == [
        "free", "ball", "hinge", "slide", "hinge",
    ]  # fmt: skip


def test_qpos_and_dof_indices_of_every_joint(tester):
    np.testing.assert_array_equal(tester.joint_qpos("root"), np.arange(0, 7))
    np.testing.assert_array_equal(tester.joint_dofs("root"), np.arange(0, 6))
    np.testing.assert_array_equal(tester.joint_qpos("shoulder"), np.arange(7, 11))
    np.testing.assert_array_equal(tester.joint_dofs("shoulder"), np.arange(6, 9))
    assert tester.joint_index("joint2_1") == 11
    assert tester.joint_index("lift") == 12
    np.testing.assert_array_equal(tester.joint_dofs("joint2"), [11])
    np.testing.assert_array_equal(tester.dof_qpos, [-1] * 9 + [11, 12, 13])


@pytest.mark.parametrize("joint", ["root", "shoulder"])
def test_joint_index_of_a_free_or_ball_joint_points_to_its_index_arrays(tester, joint):
    with pytest.raises(cq.InvalidInputError, match=r"joint_qpos.*joint_dofs"):
        tester.joint_index(joint)


def test_unknown_joint(tester):
    with pytest.raises(cq.UnknownNameError, match="did you mean 'shoulder'"):
        tester.joint_qpos("sholder")


def test_limits_per_coordinate_and_per_dof(tester):
    inf = np.inf
    expected = np.full(14, -inf), np.full(14, inf)
    expected[0][11], expected[1][11] = -2.0, 0.5  # the knee (its class's range)
    expected[0][12], expected[1][12] = 0.01, 0.1  # lift
    np.testing.assert_array_equal(tester.lower, expected[0])
    np.testing.assert_array_equal(tester.upper, expected[1])
    np.testing.assert_array_equal(tester.dof_lower, [-inf] * 9 + [-2.0, 0.01, -inf])
    np.testing.assert_array_equal(tester.dof_upper, [inf] * 9 + [0.5, 0.1, inf])
    for array in (tester.lower, tester.upper, tester.dof_lower, tester.dof_upper):
        with pytest.raises(ValueError):
            array[0] = 0.0


def test_neutral_is_qpos0_clipped_into_the_limits(tester):
    q = tester.q_neutral()
    expected = tester.mj_model.qpos0.copy()
    expected[12] = 0.01  # lift's range excludes 0
    np.testing.assert_array_equal(q, expected)
    np.testing.assert_array_equal(q[:7], [0, 0, 0.5, np.cos(0.15), 0, 0, np.sin(0.15)])


def test_keyframes(tester):
    assert tester.keyframe_names == ["home", "key1"]
    np.testing.assert_array_equal(tester.q_keyframe("home"), HOME)
    with pytest.raises(cq.UnknownNameError, match="valid choices: home, key1"):
        tester.q_keyframe("stand")


def test_integrate_and_difference_are_inverse_and_keep_quaternions_unit(tester, rng):
    for _ in range(50):
        q = random_q(tester, rng)
        dq = rng.uniform(-1.0, 1.0, tester.nv)
        moved = tester.integrate(q, dq)
        for joint in ("root", "shoulder"):
            quat = moved[tester.joint_qpos(joint)[-4:]]
            assert abs(np.linalg.norm(quat) - 1.0) <= 1e-12
        np.testing.assert_allclose(tester.difference(q, moved), dq, rtol=0, atol=1e-10)
        back = tester.integrate(q, tester.difference(q, moved))
        np.testing.assert_allclose(back, moved, rtol=0, atol=1e-12)


def test_integrate_is_plain_addition_on_hinges_and_slides(tester):
    q = tester.q_keyframe("home")
    dq = np.zeros(tester.nv)
    dq[9:] = [0.1, -0.02, 0.3]
    moved = tester.integrate(q, dq)
    np.testing.assert_array_equal(moved[:11], q[:11])
    np.testing.assert_allclose(moved[11:], q[11:] + [0.1, -0.02, 0.3], rtol=0, atol=1e-15)


def test_configurations_are_checked_never_normalised(tester):
    q = tester.q_keyframe("home")
    q[7:11] *= 1.001
    with pytest.raises(cq.InvalidInputError, match=r"ball joint 'shoulder'.*norm 1\.001"):
        tester.check_configuration(q)
    with pytest.raises(cq.InvalidInputError, match="'root'"):
        tester.integrate(np.zeros(14), np.zeros(12))
    with pytest.raises(cq.InvalidInputError, match=r"shape \(14,\)"):
        tester.frame_position(np.zeros(12), "foot")
    with pytest.raises(cq.InvalidInputError, match=r"dq must have shape \(12,\)"):
        tester.integrate(tester.q_neutral(), np.zeros(14))
    q = tester.q_neutral()
    q[12] = np.nan
    with pytest.raises(cq.InvalidInputError, match="lift"):
        tester.check_configuration(q)
    # Within the tolerance, q passes as it is.
    q = tester.q_neutral()
    q[7:11] *= 1 + 1e-7
    assert tester.check_configuration(q) is not None


def test_frames_are_bodies_then_sites(tester):
    # Site 2 is unnamed; site "slider" has the name of a body.
    assert tester.frame_names == [
        "base", "upper", "lower", "slider", "imu", "foot", "site2", "slider_1",
    ]  # fmt: skip
    lower = mujoco.mj_name2id(tester.mj_model, mujoco.mjtObj.mjOBJ_BODY, "lower")
    assert tester.body_id("foot") == tester.body_id("lower") == lower
    body, position, rotation = tester.frame_body("foot")
    assert body == lower
    np.testing.assert_array_equal(position, [0, 0, -0.2])
    np.testing.assert_array_equal(rotation, np.eye(3))
    body, position, rotation = tester.frame_body("site2")
    np.testing.assert_allclose(rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    body, position, rotation = tester.frame_body("base")
    np.testing.assert_array_equal(position, np.zeros(3))
    np.testing.assert_array_equal(rotation, np.eye(3))


def test_site_poses_are_mujocos_own(tester, rng):
    model = tester.mj_model
    data = mujoco.MjData(model)
    sites = {"imu": 0, "foot": 1, "site2": 2, "slider_1": 3}
    for _ in range(20):
        q = random_q(tester, rng)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for frame, site in sites.items():
            p, R = tester.frame_pose(q, frame)
            np.testing.assert_allclose(p, data.site_xpos[site], rtol=0, atol=1e-12)
            np.testing.assert_allclose(R, data.site_xmat[site].reshape(3, 3), rtol=0, atol=1e-12)
        # A site relative to another: in the other's frame.
        p, R = tester.frame_pose(q, "foot", relative_to="imu")
        R_imu = data.site_xmat[0].reshape(3, 3)
        expected = R_imu.T @ (data.site_xpos[1] - data.site_xpos[0])
        np.testing.assert_allclose(p, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(R, R_imu.T @ data.site_xmat[1].reshape(3, 3), atol=1e-12)


@pytest.mark.parametrize(
    ("frame", "relative_to"),
    [("foot", None), ("foot", "imu"), ("site2", "slider_1"), ("imu", "foot"), ("lower", "base")],
)
def test_frame_jacobians_against_finite_differences_in_the_tangent_space(
    tester, rng, frame, relative_to
):
    # Central differences along each dof through integrate, h = 1e-6: tolerance 1e-7.
    h = 1e-6
    for _ in range(5):
        q = random_q(tester, rng)
        jac = tester.frame_jacobian(q, frame, relative_to)
        assert jac.shape == (3, tester.nv)
        fd = np.empty_like(jac)
        for i in range(tester.nv):
            step = np.zeros(tester.nv)
            step[i] = h
            plus = tester.frame_position(tester.integrate(q, step), frame, relative_to)
            minus = tester.frame_position(tester.integrate(q, -step), frame, relative_to)
            fd[:, i] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-7)


def test_moving_joints_are_dof_indices(tester):
    assert tester.moving_joints("foot") == list(range(10))
    assert tester.moving_joints("foot", relative_to="upper") == [9]
    assert tester.moving_joints("slider_1", relative_to="imu") == [10, 11]


@pytest.mark.parametrize("source", ["tester", "scene"])
def test_pinocchio_loads_the_mjcf_and_agrees_on_every_frame(request, source, rng):
    tester = request.getfixturevalue(source)
    assert tester.pin_model is not None, tester.pin_error
    assert tester.pin_error is None
    # The unnamed knee and the two joints of one body (pinocchio's composite joint)
    # are matched through their bodies.
    assert tester.pin_joint_map["root"] == "root"
    assert tester.pin_joint_map["lift"] == tester.pin_joint_map["joint2"]
    worst = 0.0
    for _ in range(50):
        q = random_q(tester, rng)
        for frame in tester.frame_names:
            if frame in ("target", "target_site"):  # pinocchio leaves mocap bodies out
                continue
            a = tester.frame_position(q, frame)
            b = tester.frame_position(q, frame, backend="pinocchio")
            worst = max(worst, float(np.max(np.abs(a - b))))
        a = tester.frame_position(q, "foot", relative_to="imu")
        b = tester.frame_position(q, "foot", relative_to="imu", backend="pinocchio")
        worst = max(worst, float(np.max(np.abs(a - b))))
    assert worst <= 1e-9


def test_configurations_convert_to_pinocchio_and_back(tester, rng):
    q = random_q(tester, rng)
    q_pin = tester.to_pinocchio(q)
    assert q_pin.shape == (tester.pin_model.nq,)
    # pinocchio's free flyer: position, then the quaternion x, y, z, w.
    np.testing.assert_array_equal(q_pin[:7], q[[0, 1, 2, 4, 5, 6, 3]])
    np.testing.assert_allclose(tester.from_pinocchio(q_pin), q, rtol=0, atol=1e-15)


def test_include_and_assets_resolve_relative_to_the_file(scene, tester):
    assert scene.joint_names == tester.joint_names
    assert scene.mj_model.nmesh == 1  # assets/pebble.stl, through tester.xml's meshdir
    np.testing.assert_array_equal(scene.q_keyframe("home"), HOME)


def test_a_scene_with_its_own_floor_and_lights_gets_nothing_added(scene):
    model = scene.mj_model
    assert scene.added == {}
    assert model.nlight == 1 and model.light(0).name == "sun"
    planes = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    assert [model.geom(int(g)).name for g in planes] == ["floor"]
    assert scene.floor_geom == int(planes[0])
    assert [model.texture(i).name for i in range(model.ntex)] == ["grid"]
    assert [model.material(i).name for i in range(model.nmat)] == ["floor"]
    np.testing.assert_allclose(model.vis.headlight.diffuse, [0.6, 0.6, 0.6], rtol=1e-6)
    names = model.names.decode().split("\0")
    assert not any(name.startswith("chester_qp") for name in names)


def test_a_mocap_target_is_a_frame_but_not_pinocchios(scene):
    q = scene.q_neutral()
    np.testing.assert_allclose(scene.frame_position(q, "target_site"), [0.3, 0, 0.4])
    assert "target" not in {f.name for f in scene.pin_model.frames}
    with pytest.raises(cq.InvalidInputError, match=r"no body named 'target'.*backend='mujoco'"):
        scene.frame_position(q, "target_site", backend="pinocchio")


def test_a_robot_file_gets_floor_and_lights_under_names_of_its_own():
    robot = cq.Robot(TESTER)
    model = robot.mj_model
    assert robot.added == {
        "floor": ["floor"],
        "texture": ["chester_qp_grid"],
        "material": ["chester_qp_floor"],
        "lights": ["chester_qp_sun", "chester_qp_fill"],
    }
    assert robot.floor_geom == model.geom("floor").id
    assert cq.Robot(TESTER, floor_height=None).floor_geom is None


def test_added_names_never_collide_with_the_models():
    # A model that already uses every name chester_qp would add (and no lights).
    spec = mujoco.MjSpec.from_file(str(TESTER))
    spec.add_texture(name="chester_qp_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, width=8, height=8)  # fmt: skip
    spec.add_material(name="chester_qp_floor", rgba=[1, 0, 0, 1])
    spec.body("base").add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01] * 3)
    geoms = len(spec.geoms)
    robot = cq.Robot(spec, floor_height=-0.1)
    assert robot.added["floor"] == ["chester_qp_floor"]
    assert robot.added["texture"] == ["chester_qp_grid_1"]
    assert robot.added["material"] == ["chester_qp_floor_1"]
    model = robot.mj_model
    floor = model.geom("chester_qp_floor")
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_PLANE and floor.pos[2] == -0.1
    assert model.geom("floor").type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert robot.floor_geom == floor.id
    assert len(spec.geoms) == geoms  # the user's spec is left as it was


def test_an_mjmodel_is_used_as_it_is():
    model = mujoco.MjModel.from_xml_path(str(TESTER))
    robot = cq.Robot(model)
    assert robot.mj_model is model
    assert robot.added == {} and model.nlight == 0 and robot.floor_geom is None
    assert robot.joint_names == ["root", "shoulder", "joint2_1", "lift", "joint2"]
    assert robot.pin_model is None and "MjModel" in robot.pin_error
    q = robot.q_keyframe("home")
    assert robot.frame_position(q, "foot").shape == (3,)
    with pytest.raises(cq.InvalidInputError, match=r"MjModel.*backend='mujoco'"):
        robot.frame_position(q, "foot", backend="pinocchio")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("<sdf version='1.6'/>", r"<sdf>.*URDF \(<robot>\) or an MJCF file \(<mujoco>\)"),
        ("<mujoco", "not a well-formed XML file"),
        ("<mujoco><worldbody><body><geom type='sphere'/></body></worldbody></mujoco>", "size"),
    ],
)
def test_files_that_are_no_robot_are_refused_with_the_reason(tmp_path, text, match):
    path = tmp_path / "model.xml"
    path.write_text(text)
    with pytest.raises(cq.InvalidInputError, match=match):
        cq.Robot(path)


def test_a_missing_file_or_a_wrong_source_type():
    with pytest.raises(cq.InvalidInputError, match="does not exist"):
        cq.Robot(MODELS / "absent.xml")
    with pytest.raises(cq.InvalidInputError, match="URDF or MJCF file path"):
        cq.Robot(42)  # type: ignore[arg-type]
    with pytest.raises(cq.InvalidInputError, match="floating_base=True applies to a URDF"):
        cq.Robot(TESTER, floating_base=True)
