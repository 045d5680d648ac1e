"""Replay and live sessions driven from Python (the page itself: test_viewer_browser.py)."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.viewer.frame_goals import frame_scenario
from chester_qp.app.viewer.live import LiveSession
from chester_qp.app.viewer.replay import ReplayViewer, nearest_rows
from chester_qp.errors import InvalidInputError, UnknownNameError

pytest.importorskip("viser", reason="the viewer extra (viser) is not installed")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


@pytest.fixture(scope="module")
def runs(skate):
    return [skate.run(duration=1.0, mode=m, clearance=False) for m in ("hqp", "dls")]


def test_nearest_rows():
    t = np.array([0.01, 0.02, 0.03])
    assert [nearest_rows(t, x) for x in (0.0, 0.014, 0.016, 0.03, 9.0)] == [0, 0, 1, 2, 2]


def test_replay_poses_every_run_at_the_time_shown(skate, runs):
    with ReplayViewer(runs, skate, port=free_port()) as viewer:
        assert viewer.labels == ["hqp", "dls"]
        assert len(viewer.scenes) == 2
        viewer.timeline.seek(0.5)
        assert viewer.row == 49  # t = 0.50 s is the 50th step
        for scene, run in zip(viewer.scenes, runs):
            np.testing.assert_array_equal(scene.q, run.q[49])
        # The second run's robot differs from the first (dls against hqp).
        assert not np.allclose(viewer.scenes[0].q, viewer.scenes[1].q)
        # The plots draw up to the time shown.
        assert viewer.plots is not None
        assert viewer.plots.count == 50


def test_replay_refuses_a_log_of_another_robot(skate, runs, tmp_path: Path):
    other = runs[0]
    bad = cq.Rollout(**{**other.__dict__, "joint_names": other.joint_names[::-1]})
    with pytest.raises(InvalidInputError, match="does not fit scenario 'skate'"):
        ReplayViewer([runs[0], bad], skate, port=free_port())
    with pytest.raises(InvalidInputError, match="not a chester_qp log"):
        ReplayViewer(tmp_path / "missing.npz", skate, port=free_port())


def test_live_steps_follow_a_goal_set_from_a_script(skate):
    with LiveSession(skate, port=free_port(), start=False) as session:
        session.set_motion(False)  # the clock stands: only the goal moves
        for _ in range(20):
            session.step()
        name = "front_right_toe"
        task = session.scenario.task(name)
        before = session.goals.tracked_world(session.state.q, name)
        goal = before + np.array([0.0, 0.0, 0.02])
        session.set_goal(name, goal)
        session.step()
        expected = session.goals.from_world(session.state.q, name, goal)
        # The task's target is the goal, in its own frame, to rounding (1e-9 m); the
        # goal was taken into that frame one step earlier, when the frame stood still.
        np.testing.assert_allclose(task.target_position, expected, atol=1e-9)
        for _ in range(60):
            session.step()
        after = session.goals.tracked_world(session.state.q, name)
        # Gain 20/s over 0.6 s: the toe closes the 20 mm to within 1 mm.
        assert np.linalg.norm(after - goal) < 1e-3
        assert np.all(np.isfinite(session.state.q))
        # The scenario given keeps its own target: the session has copies.
        assert skate.task(name) is not task


def test_live_controls_switch_mode_gain_damping_and_reset(skate):
    with LiveSession(skate, port=free_port(), start=False) as session:
        session.step()
        session.set_mode("dls")
        session.step()
        assert session.controller.mode == "dls" and session.state.info.mode == "dls"
        session.set_gain(5.0)
        assert all(session.scenario.task(n).gain == 5.0 for n in session.goals.names)
        session.set_damping(damping=1e-3, dls_damping=0.2)
        assert session.damping[0] == 1e-3 and session.dls_damping == 0.2
        session.set_goal("front_left_toe", [0.0, 0.0, 0.0])
        session.reset()
        assert session.state.steps == 0 and session.held_goals() == {}
        np.testing.assert_array_equal(session.state.q, skate.q_start)
        with pytest.raises(UnknownNameError, match="valid choices: dls, hqp, weighted"):
            session.set_mode("fast")
        with pytest.raises(UnknownNameError, match="point task"):
            session.set_goal("nose", [0, 0, 0])
        with pytest.raises(InvalidInputError, match="goal of 'front_left_toe'"):
            session.set_goal("front_left_toe", [0, np.nan, 0])


def test_live_in_real_time_takes_steps_and_sends_frames(skate):
    import time

    with LiveSession(skate, port=free_port(), fps=30) as session:
        deadline = time.monotonic() + 20.0
        while session.state.steps < 50 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert session.state.steps >= 50, session.state.error
        assert session.state.frames >= 2
        assert session.state.error is None
        assert "step time: median" in session.panel.readouts()


def test_frame_goals_on_another_robot():
    xml = """
    <mujoco>
      <compiler angle="radian"/>
      <worldbody>
        <body name="upper" pos="0 0 0.5">
          <joint name="shoulder" type="hinge" axis="0 1 0" range="-2 2"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" group="1"/>
          <body name="lower" pos="0.3 0 0">
            <joint name="elbow" type="hinge" axis="0 1 0" range="-2.5 2.5"/>
            <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.025" group="1"/>
            <site name="tip" pos="0.3 0 0"/>
          </body>
        </body>
      </worldbody>
    </mujoco>"""
    import mujoco

    robot = cq.Robot(mujoco.MjSpec.from_string(xml))
    q0 = np.array([0.3, 0.6])
    scenario = frame_scenario(robot, ["tip"], q_start=q0)
    with LiveSession(scenario, port=free_port(), start=False) as session:
        goal = robot.frame_position(q0, "tip") + np.array([0.05, 0.0, 0.05])
        session.set_goal("tip", goal)
        for _ in range(100):
            session.step()
        assert np.linalg.norm(robot.frame_position(session.state.q, "tip") - goal) < 1e-3
    with pytest.raises(InvalidInputError, match="at least one frame"):
        frame_scenario(robot, [])
    with pytest.raises(UnknownNameError):
        frame_scenario(robot, ["hand"])
