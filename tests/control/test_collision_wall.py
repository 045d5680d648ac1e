"""An arm driven into a wall stops at the minimum distance, not inside it: UR5 (from
example-robot-data) with a box wall and a ball on its tool added to its MuJoCo
specification, the tool driven to a point behind the wall, with collision avoidance
of every link and the ball against the wall as a hard constraint and as an
inequality task above the tool's task, in both QP modes.

(The ball leads: the links' convex meshes stay behind it. Where two flat faces meet
a flat wall, the distance has a kink that the witness points' Jacobian does not
see, and a face may then settle a few millimetres inside the margin.)"""

import warnings

import mujoco
import numpy as np
import pytest
from conftest import EXAMPLE_ROBOTS, needs_example_robot_data

import chester_qp as cq
from chester_qp.model.loading import load_model

ROBOTS = EXAMPLE_ROBOTS
pytestmark = needs_example_robot_data

MIN_DISTANCE = 0.05  # m
STEPS, DT = 400, 0.01
# Kept strictly (a hard constraint, or a task in hqp): each step keeps the linearised
# distance at or above the damper's bound, and the true distance differs by the
# second-order term of a step, which vanishes as the arm slows down at the wall:
# measured never inside (1e-11 m outside at the end).
INSIDE_TOL = 1e-8  # m
# A task in weighted mode is a penalty at its level's weight (1) against the tool's
# (1e-2): it gives way by what that trade leaves, measured 1.8e-5 m.
PENALTY_TOL = 1e-4  # m
ARRIVED_TOL = 1e-3  # m: the tool's shapes end this close to the minimum distance


@pytest.fixture(scope="module")
def arm_and_wall():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        spec = load_model(ROBOTS / "ur_description/urdf/ur5_robot.urdf", floor_height=None).spec
    robot = cq.Robot(spec, floor_height=None)
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:] = q0
    mujoco.mj_kinematics(robot.mj_model, data)
    body = robot.mj_model.body("tool0").id
    tool, out = data.xpos[body].copy(), data.xmat[body].reshape(3, 3)[:, 2].copy()
    # A ball on the flange, and a wall across the flange's axis 10 cm ahead of the
    # ball; the goal 10 cm inside the wall.
    radius = 0.03
    ball = tool + (radius + 0.01) * out
    spec.body("tool0").add_geom(
        name="tool_ball",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[radius, 0, 0],
        pos=[0, 0, radius + 0.01],
    )
    facing = np.zeros(4)
    mujoco.mju_quatZ2Vec(facing, out)
    wall = spec.worldbody.add_body(
        name="wall", pos=ball + (radius + 0.10 + 0.02) * out, quat=facing
    )
    wall.add_geom(
        name="wall",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.25, 0.25, 0.02],
        contype=1,
        conaffinity=1,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = cq.Robot(spec, floor_height=None)
    goal = ball + (radius + 0.10 + 0.10) * out
    return robot, q0, goal


def _run(robot, q0, goal, mode, as_task):
    tool = cq.PointTask("tool0", gain=10.0, offset=[0.0, 0.0, 0.04])  # the ball's centre
    tool.set_target(goal)
    avoid = cq.CollisionAvoidance(("*", "wall"), min_distance=MIN_DISTANCE, gain=10.0)
    posture = cq.PostureTask({j: float(v) for j, v in zip(robot.joint_names, q0)}, gain=1.0)
    # An arm's own speed limits: a step moves no joint more than 0.02 rad.
    limits = [cq.JointLimits(), cq.VelocityLimits(dict.fromkeys(robot.joint_names, 2.0))]
    if as_task:
        levels, constraints = [[avoid], [tool], [posture]], limits
    else:
        levels, constraints = [[tool], [posture]], [*limits, avoid]
    ctrl = cq.Controller(robot, levels, constraints, mode=mode, solver="daqp")
    m = robot.mj_model
    data = mujoco.MjData(m)
    q, closest = q0.copy(), []
    for _ in range(STEPS):
        q, info = ctrl.step(q, DT)
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        closest.append(float(np.min(avoid.distances(m, data, 1.0))))
    return np.array(closest), q, info


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
@pytest.mark.parametrize("as_task", [False, True], ids=["constraint", "task"])
def test_an_arm_driven_into_a_wall_stops_at_the_minimum_distance(arm_and_wall, mode, as_task):
    robot, q0, goal = arm_and_wall
    closest, q, info = _run(robot, q0, goal, mode, as_task)
    assert closest[0] > MIN_DISTANCE  # it starts clear of the wall ...
    tol = PENALTY_TOL if (as_task and mode == "weighted") else INSIDE_TOL
    assert closest.min() >= MIN_DISTANCE - tol  # ... never gets inside the margin ...
    assert closest[-1] == pytest.approx(MIN_DISTANCE, abs=ARRIVED_TOL)  # ... and ends on it
    assert np.all(np.isfinite(q))
    if as_task and mode == "hqp":
        # The record names the pairs on their bound at the top level, none violated.
        assert info.active_bounds[0]
        assert all("wall" in name for name in info.active_bounds[0])
        assert info.bound_violations[0] == {}
    if not as_task:
        # As a hard constraint: the record names its pairs on their bound, none beyond.
        assert info.active_constraints["collision_avoidance"]
        assert all("wall" in name for name in info.active_constraints["collision_avoidance"])
        assert info.constraint_violations == {"collision_avoidance": {}}
        assert info.active_bounds == []  # no level has bounded rows of its own


def test_without_avoidance_the_arm_goes_into_the_wall(arm_and_wall):
    robot, q0, goal = arm_and_wall
    tool = cq.PointTask("tool0", gain=10.0, offset=[0.0, 0.0, 0.04])
    tool.set_target(goal)
    ctrl = cq.Controller(robot, [[tool]], [cq.JointLimits()])
    avoid = cq.CollisionAvoidance(("*", "wall"), min_distance=MIN_DISTANCE)
    m = robot.mj_model
    data = mujoco.MjData(m)
    q = q0.copy()
    for _ in range(STEPS):
        q, _ = ctrl.step(q, DT)
    data.qpos[:] = q
    mujoco.mj_kinematics(m, data)
    assert np.min(avoid.distances(m, data, 1.0)) < 0.0  # inside the wall
