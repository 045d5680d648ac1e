"""Real robot models as users bring them: MuJoCo Menagerie's Go1, G1 and iiwa scenes
(from the shared folder beside the checkout, ``../shared/robots``) and URDFs of
example-robot-data (Go1, Panda, UR5). Each is skipped, with the reason, where its
models are not installed."""

import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import EXAMPLE_ROBOTS, needs_example_robot_data

import chester_qp as cq

SHARED = Path(__file__).resolve().parents[3] / "shared" / "robots"
needs_shared = pytest.mark.skipif(
    not SHARED.is_dir(),
    reason=f"the shared robot models ({SHARED}) are not beside this checkout",
)


ROBOTS = EXAMPLE_ROBOTS
needs_erd = needs_example_robot_data


def _agreement(robot: cq.Robot, rng: np.random.Generator, samples: int = 10) -> float:
    """Largest gap (m) between MuJoCo's and pinocchio's positions of the frames
    pinocchio has, over random configurations."""
    q = robot.q_neutral()
    frames = []
    for frame in robot.frame_names:
        try:
            robot.frame_position(q, frame, backend="pinocchio")
            frames.append(frame)
        except cq.InvalidInputError:  # a mocap target, which pinocchio leaves out
            pass
    assert len(frames) >= robot.mj_model.njnt
    worst = 0.0
    for _ in range(samples):
        q = robot.integrate(robot.q_neutral(), rng.uniform(-1.0, 1.0, robot.nv))
        for frame in frames:
            a = robot.frame_position(q, frame)
            b = robot.frame_position(q, frame, backend="pinocchio")
            worst = max(worst, float(np.max(np.abs(a - b))))
    return worst


# -- MuJoCo Menagerie -------------------------------------------------------------------


@needs_shared
def test_go1_scene(rng):
    robot = cq.Robot(SHARED / "unitree_go1" / "scene.xml")
    assert (robot.nq, robot.nv) == (19, 18)
    root = robot.joint_names[0]
    assert robot.joint_type(root) == "free"
    np.testing.assert_array_equal(robot.joint_qpos(root), np.arange(7))
    # The scene has its floor and light: nothing is added.
    assert robot.added == {}
    assert robot.floor_geom == robot.mj_model.geom("floor").id
    home = robot.q_keyframe("home")
    assert np.all(home >= robot.lower) and np.all(home <= robot.upper)
    robot.check_configuration(home)
    for foot in ("FR", "FL", "RR", "RL"):  # sites
        site = robot.mj_model.site(foot).id
        data = mujoco.MjData(robot.mj_model)
        data.qpos[:] = home
        mujoco.mj_kinematics(robot.mj_model, data)
        np.testing.assert_allclose(
            robot.frame_position(home, foot), data.site_xpos[site], rtol=0, atol=1e-12
        )
    assert robot.pin_error is None
    assert _agreement(robot, rng) <= 1e-9


@needs_shared
def test_g1_scene(rng):
    robot = cq.Robot(SHARED / "unitree_g1" / "scene.xml")
    assert (robot.nq, robot.nv) == (44, 43)
    assert "stand" in robot.keyframe_names
    assert {"left_foot", "right_foot", "imu"} <= set(robot.frame_names)
    assert robot.pin_error is None
    assert _agreement(robot, rng, samples=3) <= 1e-9


@needs_shared
def test_iiwa_scene(rng):
    robot = cq.Robot(SHARED / "kuka_iiwa_14" / "scene.xml")
    assert (robot.nq, robot.nv) == (7, 7)
    q = robot.q_keyframe("home")
    p, R = robot.frame_pose(q, "attachment_site")
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:] = q
    mujoco.mj_kinematics(robot.mj_model, data)
    site = robot.mj_model.site("attachment_site").id
    np.testing.assert_allclose(p, data.site_xpos[site], rtol=0, atol=1e-12)
    np.testing.assert_allclose(R.ravel(), data.site_xmat[site], rtol=0, atol=1e-12)
    assert _agreement(robot, rng) <= 1e-9


# -- example-robot-data -----------------------------------------------------------------


def _load(relative: str, **options) -> tuple[cq.Robot, list[str]]:
    assert ROBOTS is not None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = cq.Robot(ROBOTS / relative, **options)
    return robot, [str(w.message) for w in caught]


@needs_erd
def test_go1_urdf_with_a_floating_base(rng):
    robot, messages = _load("go1_description/urdf/go1.urdf", floating_base=True)
    # Its visuals are COLLADA: left out, with one warning naming them.
    assert any("visual meshes left out" in m and "trunk.dae" in m for m in messages)
    assert (robot.nq, robot.nv) == (19, 18)
    assert {"trunk", "FR_foot", "FL_foot", "RR_foot", "RL_foot", "imu_link"} <= set(
        robot.frame_names
    )
    assert robot.pin_error is None
    assert _agreement(robot, rng) <= 1e-9


@needs_erd
def test_panda_urdf(rng):
    robot, messages = _load("panda_description/urdf/panda.urdf")
    assert any("visual meshes left out" in m and "link0.dae" in m for m in messages)
    assert robot.nq == robot.nv == 9
    assert {"panda_hand", "panda_hand_tcp", "panda_link8"} <= set(robot.frame_names)
    assert robot.mj_model.nmesh >= 9  # the STL collision meshes are in
    assert _agreement(robot, rng) <= 1e-9


@needs_erd
def test_ur5_urdf(rng):
    robot, _ = _load("ur_description/urdf/ur5_robot.urdf")
    assert robot.nq == 6
    assert "tool0" in robot.frame_names
    assert _agreement(robot, rng) <= 1e-9
