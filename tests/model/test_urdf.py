"""URDF files as users have them: package:// meshes, meshes MuJoCo cannot read, links on
fixed joints kept as frames, continuous joints, joints in any order, a floating base;
MuJoCo and pinocchio agreeing on every frame."""

import shutil
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.model.urdf import resolve_mesh

MODELS = Path(__file__).parent / "models" / "urdf"
PACKAGE = MODELS / "tinybot_description"
TINYBOT = PACKAGE / "urdf" / "tinybot.urdf"
VENDOR = MODELS / "vendor"  # holds the package gripper_parts
LINKS = {"base_link", "thigh", "foot", "forearm", "hand", "finger_link", "tool0"}


def load(**options) -> tuple[cq.Robot, list[str]]:
    """The tinybot and the messages of the warnings loading it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = cq.Robot(TINYBOT, **options)
    return robot, [str(w.message) for w in caught]


@pytest.fixture(scope="module")
def tinybot() -> cq.Robot:
    return load(package_dirs=[VENDOR])[0]


@pytest.fixture(scope="module")
def floating() -> cq.Robot:
    return load(package_dirs=[VENDOR], floating_base=True)[0]


def edited_copy(tmp_path: Path, old: str, new: str) -> Path:
    """A copy of the tinybot's package with ``old`` replaced by ``new`` in its URDF."""
    package = shutil.copytree(PACKAGE, tmp_path / PACKAGE.name)
    path = package / "urdf" / TINYBOT.name
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    return path


def random_q(robot: cq.Robot, rng: np.random.Generator) -> np.ndarray:
    return robot.integrate(robot.q_neutral(), rng.uniform(-4.0, 4.0, robot.nv))


def test_every_link_is_a_frame_fixed_ones_too(tinybot):
    assert set(tinybot.frame_names) == LINKS
    assert tinybot.joint_names == ["leg", "spin", "wrist", "finger"]
    assert [tinybot.joint_type(j) for j in tinybot.joint_names] == [
        "hinge", "hinge", "hinge", "slide",
    ]  # fmt: skip


def test_a_continuous_joint_is_an_unlimited_hinge(tinybot):
    i = tinybot.joint_index("spin")
    assert (tinybot.lower[i], tinybot.upper[i]) == (-np.inf, np.inf)
    assert (tinybot.lower[tinybot.joint_index("finger")], tinybot.upper[3]) == (0.0, 0.04)


def test_package_meshes_resolve_and_a_dae_visual_is_dropped_with_a_warning():
    robot, messages = load(package_dirs=[VENDOR])
    (message,) = messages
    assert "visual meshes left out" in message and "shell.dae" in message
    assert "finger.stl" not in message
    model = robot.mj_model
    # link.stl (own package, by package:// and by a relative path) and finger.stl
    # (found through package_dirs) are in; the COLLADA shell is not.
    files = {Path(spec_file).name for spec_file in _mesh_files(model)}
    assert files == {"link.stl", "finger.stl"}


def tinybot_geoms() -> int:
    return load(package_dirs=[VENDOR])[0].mj_model.ngeom


def _mesh_files(model: mujoco.MjModel) -> list[str]:
    paths = model.paths.decode()
    return [paths[model.mesh_pathadr[i] :].split("\0")[0] for i in range(model.nmesh)]


def test_a_package_not_found_is_dropped_with_a_warning_naming_it():
    robot, messages = load()
    (message,) = messages
    assert "not found: package://gripper_parts/meshes/finger.stl" in message
    assert "package_dirs" in message
    assert set(robot.frame_names) == LINKS


def test_a_collision_mesh_mujoco_cannot_read_is_dropped_with_a_warning(tmp_path):
    path = edited_copy(
        tmp_path,
        '<collision>\n      <geometry><box size="0.1 0.1 0.05"/></geometry>',
        "<collision>\n      <geometry><mesh "
        'filename="package://tinybot_description/meshes/shell.dae"/></geometry>',
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = cq.Robot(path, package_dirs=[VENDOR])
    (collision,) = [str(w.message) for w in caught if "collision meshes" in str(w.message)]
    assert "left out" in collision and "shell.dae" in collision
    assert set(robot.frame_names) == LINKS
    assert robot.mj_model.ngeom == tinybot_geoms() - 1


def test_the_users_folder_gets_no_new_files():
    before = sorted(p.relative_to(MODELS) for p in MODELS.rglob("*"))
    load(package_dirs=[VENDOR])
    load(package_dirs=[VENDOR], floating_base=True)
    assert sorted(p.relative_to(MODELS) for p in MODELS.rglob("*")) == before


def test_mesh_names_resolve_as_users_write_them(tmp_path):
    folder = PACKAGE / "urdf"
    mesh = (PACKAGE / "meshes" / "link.stl").resolve()
    assert resolve_mesh("package://tinybot_description/meshes/link.stl", folder) == mesh
    assert resolve_mesh("../meshes/link.stl", folder) == mesh
    assert resolve_mesh(f"file://{mesh}", folder) == mesh
    assert resolve_mesh(str(mesh), tmp_path) == mesh
    # package_dirs may hold packages or be one.
    finger = (VENDOR / "gripper_parts" / "meshes" / "finger.stl").resolve()
    assert resolve_mesh("package://gripper_parts/meshes/finger.stl", tmp_path) is None
    assert resolve_mesh("package://gripper_parts/meshes/finger.stl", tmp_path, [VENDOR]) == finger
    here = [VENDOR / "gripper_parts"]
    assert resolve_mesh("package://gripper_parts/meshes/finger.stl", tmp_path, here) == finger
    # A <compiler meshdir> for the base name, as MuJoCo users set it.
    assert resolve_mesh("package://elsewhere/link.stl", folder, meshdir="../meshes") == mesh


def test_mujoco_and_pinocchio_agree_on_every_frame(tinybot, rng):
    assert tinybot.pin_error is None
    assert tinybot.pin_joint_map == {name: name for name in tinybot.joint_names}
    # pinocchio's continuous joint has two coordinates (cos, sin).
    assert tinybot.pin_model.nq == tinybot.nq + 1
    worst = 0.0
    for _ in range(100):
        q = random_q(tinybot, rng)
        for frame in tinybot.frame_names:
            for reference in (None, "hand", "foot"):
                a = tinybot.frame_position(q, frame, reference)
                b = tinybot.frame_position(q, frame, reference, backend="pinocchio")
                worst = max(worst, float(np.max(np.abs(a - b))))
    assert worst <= 1e-9


def test_frames_on_fixed_joints_sit_where_the_urdf_puts_them(tinybot):
    q = tinybot.q_neutral()
    p, R = tinybot.frame_pose(q, "tool0", relative_to="hand")
    np.testing.assert_allclose(p, [0, 0, 0.1], atol=1e-12)
    c, s = np.cos(1.5707963), np.sin(1.5707963)
    np.testing.assert_allclose(R, [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-9)
    assert tinybot.moving_joints("tool0", relative_to="forearm") == [2]


def test_a_floating_base_is_a_free_joint_pinocchio_sees_as_its_free_flyer(floating, rng):
    assert floating.joint_names[0] == "root_joint"
    assert floating.joint_type("root_joint") == "free"
    assert (floating.nq, floating.nv) == (11, 10)
    assert floating.pin_model.joints[1].shortname() == "JointModelFreeFlyer"
    worst = 0.0
    for _ in range(100):
        q = random_q(floating, rng)
        for frame in floating.frame_names:
            a = floating.frame_position(q, frame)
            b = floating.frame_position(q, frame, backend="pinocchio")
            worst = max(worst, float(np.max(np.abs(a - b))))
    assert worst <= 1e-9
    q = random_q(floating, rng)
    np.testing.assert_allclose(floating.from_pinocchio(floating.to_pinocchio(q)), q, atol=1e-15)


def test_a_floating_base_needs_a_root_other_than_the_world():
    chester = cq.model.resources.models_dir() / "chester.urdf"
    with pytest.raises(cq.InvalidInputError, match="root link other than 'world'"):
        cq.Robot(chester, floating_base=True)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("<robot name='x'><link name='a'/><link name='b'/></robot>", "exactly one root link"),
        ("<robot name='x'><link name='a'>", "not a well-formed XML file"),
    ],
)
def test_broken_urdfs_are_refused_with_the_reason(tmp_path, text, match):
    path = tmp_path / "broken.urdf"
    path.write_text(text)
    with pytest.raises(cq.InvalidInputError, match=match):
        cq.Robot(path)


def test_a_xacro_file_is_refused_with_what_to_do(tmp_path):
    path = tmp_path / "robot.urdf.xacro"
    path.write_text("<robot xmlns:xacro='http://www.ros.org/wiki/xacro' name='x'/>")
    with pytest.raises(cq.InvalidInputError, match="expand it to a URDF first"):
        cq.Robot(path)


def test_inertias_mujoco_refuses_are_made_isotropic_with_a_warning(tmp_path):
    # A singular inertia (as on virtual links in the wild).
    path = edited_copy(
        tmp_path,
        '<mass value="0.3"/>\n      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0"',
        '<mass value="0.3"/>\n      <inertia ixx="1e-6" ixy="1e-6" ixz="1e-6" iyy="1e-6" '
        'iyz="1e-6"',
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = cq.Robot(path, package_dirs=[VENDOR])
    messages = [str(w.message) for w in caught]
    assert any("the inertias of links ['thigh'] are not valid" in m for m in messages)
    body = robot.body_id("thigh")
    # Isotropic, of the same trace (3e-6 with izz = 1e-3 left as it was).
    trace = 1e-6 + 1e-6 + 0.001
    np.testing.assert_allclose(robot.mj_model.body_inertia[body], [trace / 3] * 3, rtol=1e-12)
