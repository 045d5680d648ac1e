"""Goals and tracked points in the world, for the replay's markers and the live goals."""

from __future__ import annotations

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.viewer.goals import PointGoals, goal_tracks


@pytest.fixture(scope="module")
def skate():
    scenario = cq.load_scenario("skate")
    return scenario, scenario.run(duration=1.0, clearance=False)


def test_the_distance_from_goal_to_point_is_the_logged_tracking_error(skate):
    scenario, rollout = skate
    tracks = goal_tracks(scenario, rollout.q, rollout.t)
    assert tracks.names == ["front_left_toe", "rear_left_toe", "front_right_toe", "rear_right_toe"]
    for name in tracks.names:
        gap = np.linalg.norm(tracks.goal[name] - tracks.point[name], axis=1)
        # The log's error is on the task's axes; the markers fill the others from the
        # point, so the two agree to rounding (1e-9 m).
        np.testing.assert_allclose(gap, rollout.task_error[name], atol=1e-9)


def test_world_and_task_frames_round_trip(skate):
    scenario, rollout = skate
    goals = PointGoals(scenario)
    q = rollout.q[-1]
    world = np.array([0.3, -0.2, 0.5])
    for name in goals.names:
        back = goals.to_world(q, name, goals.from_world(q, name, world))
        np.testing.assert_allclose(back, world, atol=1e-12)
    # The toe tasks are in world_yaw_d: a frame that turns with the yaw, so the
    # task-frame point differs from the world one.
    assert not np.allclose(goals.from_world(q, "front_right_toe", world), world)
