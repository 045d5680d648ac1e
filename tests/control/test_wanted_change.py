"""The wanted change's cap and the damping of weak directions that grows with the
residual (``chester_qp.control.wanted_change``): their maths on small matrices, and a
leg at its straight-leg singularity whose toe is asked 8 cm past its reach, which the
steps must approach without taking turns."""

import numpy as np
import pytest
from conftest import BOARD_COUPLING, LOCKED_SHOULDERS, WORLD_BASE, bent_configuration, set_joints

import chester_qp as cq
from chester_qp.control.wanted_change import (
    NOT_FINITE,
    OVER_CAP,
    RESIDUAL_DAMPING,
    WITHIN_CAPS,
    floor_weak_directions,
    wanted_state,
)
from chester_qp.kernels import squares_finite

DT = 0.01
TOE = "front_right_toe_link"


def test_weak_directions_are_floored_at_the_curvature_and_strong_ones_kept():
    rng = np.random.default_rng(7)
    U, _ = np.linalg.qr(rng.normal(size=(4, 3)))
    V, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    sigma = np.array([1.0, 0.1, 0.001])
    rows = U @ np.diag(sigma) @ V.T
    H = rows.T @ rows + 1e-6 * np.eye(3)
    floored = floor_weak_directions(rows, H, 0.02)  # σ² = 1e-2 and 1e-6 lie below 0.02
    curvature = V.T @ floored @ V
    expected = np.diag([1.0, 0.02, 0.02]) + 1e-6 * np.eye(3)
    np.testing.assert_allclose(curvature, expected, atol=1e-12)
    # No direction that weak: H itself, untouched (the same object).
    assert floor_weak_directions(rows, H, 1e-7) is H
    assert floor_weak_directions(rows, H, 0.0) is H


def test_a_direction_the_rows_do_not_move_is_not_floored():
    rows = np.array([[1.0, 0.0], [0.0, 0.0]])
    H = rows.T @ rows
    assert floor_weak_directions(rows, H, 0.5) is H


def straight_leg_goal(robot, beyond):
    """The front right toe's goal ``beyond`` metres below where the straight leg puts it."""
    q = set_joints(
        robot, bent_configuration(robot), {"front_right_leg": 0.0, "front_right_foot": 0.0}
    )
    return robot.frame_position(q, TOE, "world_yaw_d") + [0.0, 0.0, -beyond]


def leg_controller(robot, goal, mode, **settings):
    toe = cq.PointTask(TOE, relative_to="world_yaw_d", gain=20.0)
    toe.set_target(goal)
    elbow = cq.PostureTask({"front_right_foot": -np.pi / 2}, gain=10.0)
    still = WORLD_BASE + LOCKED_SHOULDERS + ["front_right_shoulder", "rear_right_shoulder"]
    constraints = [cq.JointLimits(), cq.JointLock(still), cq.Coupling(BOARD_COUPLING, 0.0)]
    return cq.Controller(
        robot,
        [[toe], [elbow]],
        constraints,
        mode=mode,
        solver="daqp",
        damping=[2e-4, 1e-6],
        **settings,
    )


def last_second(ctrl, robot):
    """300 steps from bent legs: the last 100 joint rates and the turns among them."""
    q = bent_configuration(robot)
    path = [q]
    for _ in range(300):
        q, _ = ctrl.step(q, DT)
        path.append(q)
    last = (np.diff(np.array(path), axis=0) / DT)[-100:]
    # A joint slower than 1e-6 rad/s is at rest: the sign of its rate is round-off.
    moving = np.abs(last) > 1e-6
    turns = (last[1:] * last[:-1] < 0) & moving[1:] & moving[:-1]
    return q, last, turns


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_a_toe_asked_past_its_straight_leg_settles_without_taking_turns(robot, mode):
    goal = straight_leg_goal(robot, 0.08)
    ctrl = leg_controller(robot, goal, mode, residual_damping=RESIDUAL_DAMPING)
    q, last, turns = last_second(ctrl, robot)
    assert turns.sum(axis=0).max() <= 2, robot.joint_names[int(turns.sum(axis=0).argmax())]
    assert np.abs(last).max() <= 0.1  # rad/s: at rest, not swinging
    # The least-squares best: the leg straight toward the goal, the toe 8 cm short of
    # it (to 1 mm: the posture below may bend the knee only where level 0 is weak).
    miss = np.linalg.norm(robot.frame_position(q, TOE, "world_yaw_d") - goal)
    assert miss == pytest.approx(0.08, abs=1e-3)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_without_residual_damping_the_leg_takes_turns(robot, mode):
    # The damping that grows with the residual is what settles the leg: off (the
    # default), the steps overshoot the straight leg and come back (on most of the last
    # second's steps).
    goal = straight_leg_goal(robot, 0.08)
    _, _, turns = last_second(leg_controller(robot, goal, mode), robot)
    assert turns.sum(axis=0).max() >= 50


@pytest.mark.parametrize("value", [-0.1, float("nan"), "0.25"])
def test_a_bad_residual_damping_is_refused_by_name(robot, value):
    with pytest.raises(cq.InvalidInputError, match="residual_damping"):
        leg_controller(robot, straight_leg_goal(robot, 0.0), "hqp", residual_damping=value)


def test_a_wanted_change_within_its_cap_reaches_the_qp_as_it_is(robot):
    from chester_qp.control.stack import TaskStack
    from chester_qp.control.wanted_change import WantedChange

    q = bent_configuration(robot)
    toe = cq.PointTask(TOE, relative_to="world_yaw_d", gain=20.0)
    toe.set_target(robot.frame_position(q, TOE, "world_yaw_d") + [0.01, 0.0, 0.0])
    elbow = cq.PostureTask({"front_right_foot": -np.pi / 2}, gain=10.0)
    stack = TaskStack([[toe], [elbow]], robot.mj_model)
    wanted = WantedChange(stack)
    A = np.zeros((stack.rows, robot.nv))
    A[:3, :3] = np.eye(3) * 0.1  # ‖A_toe‖_F = 0.1·√3
    A[3, 13] = 1.0
    r = np.array([0.01, 0.0, 0.0, 0.1])
    assert wanted.capped(A, r) is r
    far = np.array([3.0, 0.0, 4.0, 0.1])  # the toe's 5 m is over its cap, the posture's not
    capped = wanted.capped(A, far)
    np.testing.assert_allclose(np.linalg.norm(capped[:3]), 0.2 * 0.1 * np.sqrt(3), rtol=1e-12)
    np.testing.assert_allclose(capped[:3] / np.linalg.norm(capped[:3]), [0.6, 0.0, 0.8])
    assert capped[3] == 0.1


def test_the_compiled_check_of_the_wanted_change_agrees_with_numpy():
    # Three tasks of 3, 1 and 2 rows; each case scales one task's wanted change to a
    # ratio of its cap: well within, well over, and 1e-6 either side of it.
    rng = np.random.default_rng(3)
    starts, stops = np.array([0, 3, 4]), np.array([3, 4, 6])
    caps = np.array([0.2, 10.0, 0.2])
    for _ in range(50):
        A = rng.normal(size=(6, 5))
        r = rng.normal(size=6)
        sizes = np.sqrt(np.add.reduceat((A * A).sum(axis=1), starts))
        lengths = np.sqrt(np.add.reduceat(r * r, starts))
        task = rng.integers(3)
        for ratio in (0.5, 1.0 - 1e-6, 1.0 + 1e-6, 2.0):
            scaled = r * np.repeat(caps * sizes / lengths * 0.1, stops - starts)
            rows = slice(starts[task], stops[task])
            scaled[rows] *= ratio / 0.1
            norms = np.sqrt(np.add.reduceat(scaled * scaled, starts))
            expected = bool((norms > caps * sizes).any())
            state = wanted_state(A, scaled, starts, stops, caps)
            assert state == (OVER_CAP if expected else WITHIN_CAPS)
            assert expected == (ratio > 1.0)
    # Not finite exactly where squares_finite says so: a NaN, an infinity, and values
    # each finite whose squares' sum overflows (1e154² · 6 > 1.8e308).
    for bad in (np.nan, np.inf, 1e154):
        r = np.full(6, bad)
        assert not squares_finite(r)
        assert wanted_state(A, r, starts, stops, caps) == NOT_FINITE
    r = np.full(6, 1e153)  # squares finite, every task far over its cap
    assert squares_finite(r)
    assert wanted_state(A, r, starts, stops, caps) == OVER_CAP
