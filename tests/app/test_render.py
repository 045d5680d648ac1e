"""Offscreen rendering: the robot, its board and toes and the floor are in the picture;
videos have the right number of frames and size, and show the run.

Rendering needs an OpenGL context; on a machine without a display it is EGL's. mujoco
fixes its backend when imported (the test session's conftest imports it), so the
variable is set here and :func:`chester_qp.render.use_headless_gl` switches mujoco's
renderer to it before the first frame.
"""

from __future__ import annotations

import os

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.render import (
    CameraSettings,
    RenderError,
    SceneRenderer,
    frame_indices,
    render_frame,
    render_rollout,
    use_headless_gl,
)

W, H = 320, 240  # small frames keep software OpenGL fast


@pytest.fixture(scope="module")
def scenario() -> cq.Scenario:
    return cq.load_scenario("skate")


@pytest.fixture(scope="module")
def rollout(scenario) -> cq.Rollout:
    return scenario.run(duration=0.5, clearance=False)


@pytest.fixture(scope="module")
def renderer(scenario):
    with SceneRenderer(scenario.robot, W, H, scenario.render["camera"]) as r:
        yield r


def robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """The robot's visual geoms (group 1, on a body other than the world)."""
    return np.flatnonzero((model.geom_bodyid != 0) & (model.geom_group == 1))


def geoms_of(model: mujoco.MjModel, body: str, group: int = 1) -> set[int]:
    body_id = model.body(body).id
    return {
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body_id and model.geom_group[g] == group
    }


def test_headless_backend_chosen():
    assert use_headless_gl() == os.environ.get("MUJOCO_GL")
    if not os.environ.get("DISPLAY"):
        assert os.environ["MUJOCO_GL"] in ("egl", "osmesa")


def test_frame_shape(scenario, rollout):
    image = render_frame(scenario.robot, rollout.q[-1], scenario.render["camera"], W, H)
    assert image.shape == (H, W, 3)
    assert image.dtype == np.uint8
    assert image.std() > 10  # not a blank picture


def test_robot_board_toes_and_floor_are_in_view(scenario, rollout, renderer):
    """Every pixel's geom, from a segmentation render of the same scene: the floor, the
    body, the board and each of the four toes cover pixels."""
    model = scenario.robot.mj_model
    for q in (rollout.q[0], rollout.q[-1]):
        seen, counts = np.unique(renderer.segmentation(q), return_counts=True)
        pixels = dict(zip(seen.tolist(), counts.tolist()))
        floor = model.geom("floor").id
        assert pixels.get(floor, 0) > 0.2 * W * H
        for body, least in [
            ("base_link", 300),
            ("board", 300),
            ("front_left_toe_link", 5),
            ("rear_left_toe_link", 5),
            ("front_right_toe_link", 5),
            ("rear_right_toe_link", 5),
        ]:
            shown = sum(pixels.get(g, 0) for g in geoms_of(model, body))
            assert shown >= least, f"{body}: {shown} pixels"


def test_collision_shapes_are_hidden(scenario, rollout, renderer):
    model = scenario.robot.mj_model
    seen = set(np.unique(renderer.segmentation(rollout.q[-1])).tolist()) - {-1}
    assert seen, "nothing drawn"
    assert {int(model.geom_group[g]) for g in seen} <= {0, 1}


def test_picture_changes_where_the_robot_is(scenario, rollout, renderer):
    """The same camera and floor, with and without the robot's visual geoms: the robot
    accounts for a good share of the picture, and the rest is the same."""
    q = rollout.q[-1]
    with_robot = renderer.render(q).astype(int)
    renderer.option.geomgroup[1] = 0
    try:
        without = renderer.render(q).astype(int)
    finally:
        renderer.option.geomgroup[1] = 1
    changed = np.any(np.abs(with_robot - without) > 30, axis=2)
    robot_pixels = np.isin(renderer.segmentation(q), robot_geoms(scenario.robot.mj_model))
    assert changed.mean() > 0.03
    # What changed is (nearly all) where the robot is drawn; shadows make up the rest.
    assert (changed & robot_pixels).sum() > 0.8 * robot_pixels.sum()
    assert (changed & ~robot_pixels).sum() < 0.5 * changed.sum()


def test_camera_follows_the_body(scenario, rollout):
    """Moved 3 m along x, the robot is drawn at the same place in the picture."""
    q = rollout.q[-1].copy()
    moved = q.copy()
    moved[scenario.robot.joint_index("world_horiz")] -= 3.0
    geoms = robot_geoms(scenario.robot.mj_model)
    with SceneRenderer(scenario.robot, W, H, scenario.render["camera"], floor="follow") as r:
        a, b = (np.isin(r.segmentation(x), geoms) for x in (q, moved))
    assert a.sum() > 1000
    assert (a & b).sum() > 0.95 * a.sum()


def test_follow_floor_sits_under_the_robot(scenario, rollout):
    robot = scenario.robot
    floor = robot.mj_model.geom("floor").id
    original = robot.mj_model.geom_pos[floor].copy()
    with SceneRenderer(robot, W, H, floor="follow") as r:
        for q in (rollout.q[0], rollout.q[-1]):
            r.render(q)
            height = r.model.geom_pos[floor, 2]
            assert height == pytest.approx(r.lowest_point() - 1e-3, abs=1e-9)
            assert height > original[2] + 0.05  # the skate starts well above its floor
    # The robot's own model is untouched.
    np.testing.assert_array_equal(robot.mj_model.geom_pos[floor], original)


def test_frame_indices():
    t = np.arange(1, 51) * 0.01  # 0.5 s at 100 Hz, as a rollout records it
    rows = frame_indices(t, 30.0)
    assert rows.size == 15  # floor(0.49 * 30) + 1
    assert rows[0] == 0
    assert np.all(np.diff(rows) > 0)
    np.testing.assert_allclose(t[rows], t[0] + np.arange(15) / 30.0, atol=0.005 + 1e-12)
    assert frame_indices(t[:1], 30.0).tolist() == [0]
    with pytest.raises(cq.InvalidInputError, match="fps"):
        frame_indices(t, 0.0)


def test_render_rollout_writes_a_playable_mp4(scenario, rollout, tmp_path):
    done = []
    path = render_rollout(
        rollout, scenario, tmp_path / "video" / "skate.mp4", width=W, height=H,
        progress=lambda i, n: done.append((i, n)),
    )  # fmt: skip
    assert path == tmp_path / "video" / "skate.mp4"
    reader = imageio.get_reader(path)
    try:
        assert reader.get_meta_data()["fps"] == pytest.approx(30.0)
        frames = [frame for frame in reader]
    finally:
        reader.close()
    assert len(frames) == 15
    assert all(frame.shape == (H, W, 3) for frame in frames)
    assert done[-1] == (15, 15)
    # The video shows the run: its first frame is the first step's picture, up to
    # compression (mean difference of a few grey levels).
    floor = scenario.render.get("floor", "fixed")  # the video draws the scenario's floor
    first = render_frame(scenario.robot, rollout.q[0], scenario.render["camera"], W, H, floor)
    assert np.abs(frames[0].astype(int) - first.astype(int)).mean() < 6.0
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1.0


def test_render_rollout_from_a_log(scenario, rollout, tmp_path):
    log = rollout.save(tmp_path / "log.npz")
    path = render_rollout(log, None, tmp_path / "from_log.mp4", fps=10, width=160, height=120)
    reader = imageio.get_reader(path)
    try:
        assert reader.count_frames() == 5  # floor(0.49 * 10) + 1
    finally:
        reader.close()


def test_render_errors(scenario, rollout, tmp_path):
    robot = scenario.robot
    with pytest.raises(RenderError, match="even"):
        render_rollout(rollout, scenario, tmp_path / "odd.mp4", width=321, height=240)
    with pytest.raises(RenderError, match="offscreen buffer"):
        SceneRenderer(robot, 4000, 3000)
    with pytest.raises(cq.UnknownNameError, match="frame"):
        SceneRenderer(robot, W, H, {"body": "tail_link"})
    with pytest.raises(cq.InvalidInputError, match="zoom"):
        CameraSettings.from_mapping({"zoom": 2.0})
    with pytest.raises(cq.InvalidInputError, match="distance"):
        CameraSettings.from_mapping({"distance": -1.0})
    with pytest.raises(cq.InvalidInputError, match="floor"):
        SceneRenderer(robot, W, H, floor="lava")
    other = cq.Rollout(**{**rollout.__dict__, "joint_names": rollout.joint_names[::-1]})
    with pytest.raises(cq.InvalidInputError, match="joints do not match"):
        render_rollout(other, scenario, tmp_path / "x.mp4")


@pytest.mark.parametrize("fps", [1e-9, 0.5, 241.0, 1e9, float("nan"), True])
def test_frame_rates_outside_1_to_240_are_refused_before_anything_is_written(
    scenario, rollout, tmp_path, fps
):
    with pytest.raises(cq.InvalidInputError, match=r"fps must be between 1 and 240|fps must be a"):
        render_rollout(rollout, scenario, tmp_path / "x.mp4", fps=fps, width=W, height=H)
    assert list(tmp_path.iterdir()) == []
