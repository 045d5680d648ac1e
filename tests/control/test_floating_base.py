"""Steps in the tangent space of a floating-base robot: a free trunk and a ball joint
integrated on the manifold, locks of any joint exact, and strict priority keeping the
feet where they are while a lower level pushes the trunk out of reach."""

import numpy as np
import pytest
from conftest import QUADRUPED_FEET

import chester_qp as cq

FEET = QUADRUPED_FEET
DT = 0.01


def _stand(robot):
    return robot.q_keyframe("stand")


def _hold_feet(robot, q):
    feet = [cq.PointTask(foot, gain=20.0, name=foot) for foot in FEET]
    for foot in feet:
        foot.set_target(robot.frame_pose(q, foot.frame)[0])
    return feet


def _quaternions(robot, q):
    return [q[robot.joint_qpos(j)][-4:] for j in ("root", "tail_ball")]


def test_free_and_ball_joints_stay_unit_quaternions(quadruped):
    q = _stand(quadruped)
    trunk = cq.PointTask("trunk", gain=5.0)
    trunk.set_target(quadruped.frame_pose(q, "trunk")[0] + [0.05, 0.03, -0.02])
    legs = cq.PostureTask({"FR_thigh_joint": 1.0, "RL_calf_joint": -1.2}, gain=2.0)
    ctrl = cq.Controller(quadruped, [[trunk], [legs]], [cq.JointLimits()])
    for _ in range(300):
        q, _ = ctrl.step(q, DT)
    assert q.shape == (quadruped.nq,)
    for quaternion in _quaternions(quadruped, q):
        assert abs(np.linalg.norm(quaternion) - 1.0) <= 1e-12  # MuJoCo normalises them
    # The trunk reached its goal (5/s over 3 s leaves e^-15 of the error; 1e-6 m).
    assert np.linalg.norm(quadruped.frame_pose(q, "trunk")[0] - trunk.target_position) < 1e-6


def test_a_lock_holds_a_free_joint_bit_for_bit(quadruped):
    q = _stand(quadruped)
    foot = cq.PointTask("FR_foot", gain=10.0)
    foot.set_target(quadruped.frame_pose(q, "FR_foot")[0] + [0.02, 0.0, 0.03])
    ctrl = cq.Controller(quadruped, [[foot]], [cq.JointLimits(), cq.JointLock(["root"])])
    start = q.copy()
    for _ in range(50):
        q, _ = ctrl.step(q, DT)
    root = quadruped.joint_qpos("root")
    np.testing.assert_array_equal(q[root], start[root])
    assert np.linalg.norm(q - start) > 1e-3  # the leg did move


def test_the_step_is_the_tangent_space_solution(quadruped):
    """One step of a single reachable task: p(q ⊕ Δq) − p(q) equals the wanted change
    Δt (v_d + λ (p_d − p)) to second order in the step (1e-6 m here)."""
    q = _stand(quadruped)
    trunk = cq.PointTask("trunk", gain=10.0)
    p = quadruped.frame_pose(q, "trunk")[0]
    velocity = np.array([0.1, -0.05, 0.02])
    trunk.set_target(p + [0.002, 0.001, -0.001], velocity)
    ctrl = cq.Controller(quadruped, [[trunk]], [], damping=1e-12)
    q_next, _ = ctrl.step(q, DT)
    wanted = DT * (velocity + 10.0 * (trunk.target_position - p))
    moved = quadruped.frame_pose(q_next, "trunk")[0] - p
    np.testing.assert_allclose(moved, wanted, atol=1e-6, rtol=0)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_feet_held_while_the_trunk_is_pushed_out_of_reach(quadruped, mode):
    q = _stand(quadruped)
    feet = _hold_feet(quadruped, q)
    start = [f.target_position.copy() for f in feet]
    trunk = cq.PointTask("trunk", gain=5.0)
    trunk.set_target(quadruped.frame_pose(q, "trunk")[0] + [0.0, 0.0, 0.5])  # 0.5 m up
    ctrl = cq.Controller(quadruped, [feet, [trunk]], [cq.JointLimits()], mode=mode)
    for _ in range(200):
        q, info = ctrl.step(q, DT)
    slip = max(np.linalg.norm(quadruped.frame_pose(q, f.frame)[0] - s) for f, s in zip(feet, start))
    rose = quadruped.frame_pose(q, "trunk")[0][2] - start[0][2]
    assert "trunk" in info.out_of_reach  # the legs cannot stretch 0.5 m
    assert rose > 0.05  # the trunk went as high as the legs allow
    if mode == "hqp":
        assert slip <= 1e-6  # strict priority: level 0 unmoved
    else:
        assert slip > 1e-6  # weights: the feet give a little (what hqp is for)


def test_a_posture_of_free_and_ball_joints_on_the_manifold(quadruped):
    q = _stand(quadruped)
    tilt = np.array([np.cos(0.2), np.sin(0.2), 0.0, 0.0])  # 0.4 rad about x
    base = np.concatenate([[0.05, -0.02, 0.27], tilt])
    tail = np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0])  # 0.6 rad about y
    posture = cq.PostureTask({"root": base, "tail_ball": tail}, gain=10.0)
    assert posture.dim == 9  # six dofs and three
    ctrl = cq.Controller(quadruped, [[posture]], [cq.JointLimits()])
    error0 = None
    for _ in range(300):
        q, info = ctrl.step(q, DT)
        if error0 is None:
            error0 = info.task_residuals["posture"]
    goal = q.copy()
    goal[quadruped.joint_qpos("root")] = base
    goal[quadruped.joint_qpos("tail_ball")] = tail
    # q ⊖ q_d on the manifold vanishes (10/s over 3 s: e^-30 of the error; 1e-9).
    assert np.abs(quadruped.difference(goal, q)).max() < 1e-9
    for quaternion in _quaternions(quadruped, q):
        assert abs(np.linalg.norm(quaternion) - 1.0) <= 1e-12
