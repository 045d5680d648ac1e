"""Hard constraints: their own input checks, and that a controller step holds them
exactly (equalities) or never breaks them (inequalities), whatever the tasks ask."""

import math

import mink
import numpy as np
import pytest
from conftest import (
    BOARD_COUPLING,
    LOCKED_SHOULDERS,
    TOES,
    WORLD_BASE,
    bent_configuration,
    set_joints,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import chester_qp as cq
from chester_qp.constraints import Coupling, JointLimits, JointLock, Prescribed, VelocityLimits
from chester_qp.control.controller import Controller
from chester_qp.tasks import PointTask, PostureTask

LIMIT_TOL = 1e-9  # joint limits: DAQP's primal tolerance is 1e-12, the step clips round-off
EXACT_TOL = 1e-12  # locked and prescribed joints are set, not solved for
COUPLING_TOL = 1e-9  # the coupling is solved for (affine parametrisation), so round-off
DT = 0.01

# -- input checks ------------------------------------------------------------------------


@pytest.mark.parametrize("margin", [-0.1, math.nan, math.inf])
def test_joint_limits_margin_must_be_finite_and_non_negative(margin):
    with pytest.raises(cq.InvalidInputError, match=f"margin.*{margin!r}"):
        JointLimits(margin=margin)


def test_joint_limits_with_a_margin_shrink_the_model_limits(robot):
    lower, upper = JointLimits(margin=0.01).bounds(robot)
    np.testing.assert_allclose(lower, robot.lower + 0.01, atol=1e-15, rtol=0)
    np.testing.assert_allclose(upper, robot.upper - 0.01, atol=1e-15, rtol=0)


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan])
def test_velocity_limits_must_be_positive(speed):
    with pytest.raises(cq.InvalidInputError, match="'front_left_leg'"):
        VelocityLimits({"front_left_leg": speed})
    with pytest.raises(cq.InvalidInputError, match="non-empty"):
        VelocityLimits({})


def test_velocity_limits_leave_unnamed_joints_unbounded(robot):
    speeds = VelocityLimits({"front_left_leg": 2.0}).speeds(robot)
    assert speeds[robot.joint_index("front_left_leg")] == 2.0
    assert np.all(np.isinf(np.delete(speeds, robot.joint_index("front_left_leg"))))


@pytest.mark.parametrize("make", [JointLock, Prescribed])
def test_joint_sets_refuse_empty_and_repeated_joints(make):
    with pytest.raises(cq.InvalidInputError, match="at least one joint"):
        make([])
    with pytest.raises(cq.ConstraintConflictError, match="named twice"):
        make(["front_left_leg", "front_left_leg"])


def test_a_single_joint_name_is_a_set_of_one(robot):
    assert JointLock("front_left_leg").joints == ["front_left_leg"]


def test_unknown_joint_names_are_named(robot):
    with pytest.raises(cq.UnknownNameError, match="'front_left_sholder'"):
        JointLock(["front_left_sholder"]).indices(robot)
    with pytest.raises(cq.UnknownNameError, match="'attach_board'"):
        Coupling({"attach_board": 1.0}).row(robot)


def test_prescribed_values_by_name_or_in_order():
    a = Prescribed(["base_vert", "base_roll"])
    a.set_values({"base_roll": 0.2, "base_vert": -0.1})
    np.testing.assert_array_equal(a.values, [-0.1, 0.2])
    a.set_values([0.3, 0.4])
    np.testing.assert_array_equal(a.values, [0.3, 0.4])


def test_prescribed_values_must_match_the_joints():
    a = Prescribed(["base_vert", "base_roll"])
    with pytest.raises(cq.InvalidInputError, match=r"missing \['base_roll'\]"):
        a.set_values({"base_vert": 0.0})
    with pytest.raises(cq.InvalidInputError, match=r"not prescribed \['world_y'\]"):
        a.set_values({"base_vert": 0.0, "base_roll": 0.0, "world_y": 1.0})
    with pytest.raises(cq.InvalidInputError, match="2 finite values"):
        a.set_values([0.0, math.nan])
    with pytest.raises(cq.InvalidInputError, match="2 finite values"):
        a.set_values([0.0, 1.0, 2.0])
    # Float arrays (a run's own calls) take the same checks.
    for bad in (
        np.array([0.0, math.nan]),
        np.array([0.0, -math.inf]),
        np.array([0.0, 1e200]),  # its square overflows
        np.array([0.0, 1.0, 2.0]),
        np.zeros((2, 2)),
    ):
        with pytest.raises(cq.InvalidInputError, match="2 finite values"):
            a.set_values(bad)


def test_prescribed_values_from_a_float_array_are_a_copy():
    a = Prescribed(["base_vert", "base_roll"])
    given = np.array([0.3, -0.4])
    a.set_values(given)
    given[0] = 9.0
    np.testing.assert_array_equal(a.values, [0.3, -0.4])


def test_coupling_needs_finite_non_zero_coefficients():
    with pytest.raises(cq.InvalidInputError, match="non-empty"):
        Coupling({})
    with pytest.raises(cq.InvalidInputError, match=r"board: .*'attach-board': 0\.0"):
        Coupling({"attach-board": 0.0}, name="board")
    with pytest.raises(cq.InvalidInputError, match="finite"):
        Coupling({"attach-board": math.nan})
    with pytest.raises(cq.InvalidInputError, match="finite"):
        Coupling({"attach-board": 1.0}, value=math.inf)


def test_coupling_row_and_error(robot):
    coupling = Coupling(BOARD_COUPLING, value=0.1)
    q = set_joints(
        robot,
        np.zeros(robot.nq),
        {"attach-board": 0.3, "front_left_leg": 0.2, "front_left_foot": -1},
    )
    assert coupling.error(robot, q) == pytest.approx(0.3 + 0.2 - 1.0 - 0.1, abs=1e-15)
    assert coupling.joints == list(BOARD_COUPLING)


# -- a controller step holds them: properties over random problems -----------------------

AXES = ["x", "y", "z", "xy", "xz", "yz", "xyz"]
REFERENCES = [None, "world_yaw_d", "base_link"]
FEET = [f"{leg}_foot" for leg in cq.Chester.LEGS]
POSTURE_JOINTS = [*FEET, "front_right_leg", "rear_right_shoulder", "attach-board"]


def unit_vector(size):
    return st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=size, max_size=size).map(
        np.array
    )


@st.composite
def problems(draw, robot):
    """A configuration within limits, tasks on random levels with random targets and
    gains, and the skate's constraints with random prescribed values."""
    lower, upper = np.maximum(robot.lower, -2.0), np.minimum(robot.upper, 2.0)
    q = lower + draw(unit_vector(robot.nq)) * (upper - lower)
    if draw(st.booleans()):
        # Start on the board relation (as the skate does), or anywhere: the coupling
        # holds after one step either way, since attach-board can reach −(leg + foot).
        board = robot.joint_index("attach-board")
        leg, foot = robot.joint_index("front_left_leg"), robot.joint_index("front_left_foot")
        q[board] = np.clip(-(q[leg] + q[foot]), robot.lower[board], robot.upper[board])
    tasks = []
    for frame in TOES:
        axes = draw(st.sampled_from(AXES))
        task = PointTask(
            frame,
            relative_to=draw(st.sampled_from(REFERENCES)),
            axes=axes,
            gain=draw(st.floats(0.0, 100.0)),
        )
        # A target up to 0.3 m away, reachable or not, and a feedforward velocity.
        offset = (draw(unit_vector(3)) * 2 - 1) * 0.3 / math.sqrt(3)
        p = robot.frame_position(q, frame, task.relative_to)
        task.set_target(p + offset, (draw(unit_vector(3)) * 2 - 1))
        tasks.append(task)
    joints = draw(st.lists(st.sampled_from(POSTURE_JOINTS), min_size=1, max_size=4, unique=True))
    targets = {}
    for joint, u in zip(joints, draw(unit_vector(len(joints)))):
        i = robot.joint_index(joint)
        targets[joint] = robot.lower[i] + u * (robot.upper[i] - robot.lower[i])
    tasks.append(PostureTask(targets, gain=draw(st.floats(0.0, 100.0))))
    # Random level structure: every task on one of three levels or left out.
    where = draw(st.lists(st.integers(-1, 2), min_size=len(tasks), max_size=len(tasks)))
    if all(w < 0 for w in where):
        where[0] = 0
    levels = [[t for t, w in zip(tasks, where) if w == k] for k in range(3)]
    levels = [level for level in levels if level]
    prescribed = Prescribed(WORLD_BASE)
    idx = [robot.joint_index(j) for j in WORLD_BASE]
    values = robot.lower[idx] + draw(unit_vector(len(idx))) * (robot.upper[idx] - robot.lower[idx])
    prescribed.set_values(values)
    constraints = [
        JointLimits(),
        JointLock(LOCKED_SHOULDERS),
        prescribed,
        Coupling(BOARD_COUPLING),
    ]
    damping = draw(st.sampled_from([1e-6, 1e-4, 1e-2]))
    return q, levels, constraints, values, damping


def solved_step(controller, q):
    """The controller's step. (A lower level that a backend calls infeasible keeps the
    levels above's step, so a feasible stack never raises SolverError here.)"""
    return controller.step(q, DT)


def check_hard_constraints(robot, q, q_next, values):
    assert np.all(np.isfinite(q_next))
    assert np.all(q_next >= robot.lower - LIMIT_TOL), "below a joint limit"
    assert np.all(q_next <= robot.upper + LIMIT_TOL), "above a joint limit"
    locked = [robot.joint_index(j) for j in LOCKED_SHOULDERS]
    np.testing.assert_allclose(q_next[locked], q[locked], atol=EXACT_TOL, rtol=0)
    prescribed = [robot.joint_index(j) for j in WORLD_BASE]
    np.testing.assert_allclose(q_next[prescribed], values, atol=EXACT_TOL, rtol=0)
    board = q_next[[robot.joint_index(j) for j in BOARD_COUPLING]].sum()
    assert abs(board) <= COUPLING_TOL


HYPOTHESIS = settings(
    max_examples=250,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
@HYPOTHESIS
@given(data=st.data())
def test_hard_constraints_hold_after_one_step(robot, mode, data):
    q, levels, constraints, values, damping = data.draw(problems(robot))
    controller = Controller(robot, levels, constraints, mode=mode, damping=damping)
    q_next, info = solved_step(controller, q)
    check_hard_constraints(robot, q, q_next, values)
    assert len(info.level_residuals) == len(levels)
    assert np.all(np.isfinite(info.level_residuals))


@settings(HYPOTHESIS, max_examples=40)
@given(data=st.data())
def test_hard_constraints_hold_over_a_few_steps(robot, data):
    """Steps chained from the previous result, with new prescribed values each step."""
    q, levels, constraints, values, damping = data.draw(problems(robot))
    controller = Controller(robot, levels, constraints, mode="hqp", damping=damping)
    prescribed = constraints[2]
    idx = [robot.joint_index(j) for j in WORLD_BASE]
    for _ in range(5):
        q_next, _ = solved_step(controller, q)
        check_hard_constraints(robot, q, q_next, values)
        q = q_next
        values = np.clip(
            values + data.draw(unit_vector(len(idx))) * 0.02 - 0.01,
            robot.lower[idx],
            robot.upper[idx],
        )
        prescribed.set_values(values)


@settings(HYPOTHESIS, max_examples=40)
@given(data=st.data())
def test_velocity_limits_hold(robot, data):
    """|Δq| ≤ v_max dt on the bounded joints, beside the position limits."""
    q, levels, constraints, _, damping = data.draw(problems(robot))
    # The coupling is left out: it may ask attach-board for a jump beyond its speed.
    legs = [f"{leg}_{part}" for leg in cq.Chester.LEGS for part in ("leg", "foot")]
    speeds = {j: data.draw(st.floats(0.5, 20.0)) for j in legs}
    constraints = [*constraints[:3], VelocityLimits(speeds)]
    mode = data.draw(st.sampled_from(["hqp", "weighted"]))
    q_next, _ = solved_step(Controller(robot, levels, constraints, mode=mode, damping=damping), q)
    for joint, speed in speeds.items():
        i = robot.joint_index(joint)
        assert abs(q_next[i] - q[i]) <= speed * DT + LIMIT_TOL, joint
    assert np.all(q_next >= robot.lower - LIMIT_TOL) and np.all(q_next <= robot.upper + LIMIT_TOL)


def test_joint_limit_margin_is_kept(robot):
    q = set_joints(robot, bent_configuration(robot), {"front_right_shoulder": 0.45})
    posture = PostureTask({"front_right_shoulder": 3.0, "front_right_foot": 3.0}, gain=100.0)
    controller = Controller(robot, [[posture]], [JointLimits(margin=0.05)])
    q_next, info = controller.step(q, DT)
    for joint in ("front_right_shoulder", "front_right_foot"):
        i = robot.joint_index(joint)
        assert q_next[i] == pytest.approx(robot.upper[i] - 0.05, abs=LIMIT_TOL)
        assert f"{joint}<=upper" in info.active


def test_a_mink_limit_stands_beside_the_others(robot):
    """mink.VelocityLimit as a constraint: |Δq| ≤ v dt on its joints."""
    q = bent_configuration(robot)
    posture = PostureTask({"front_right_leg": -2.0, "rear_right_foot": 1.5}, gain=50.0)
    limit = mink.VelocityLimit(robot.mj_model, {"front_right_leg": 1.0, "rear_right_foot": 2.0})
    controller = Controller(robot, [[posture]], [JointLimits(), limit])
    q_next, _ = controller.step(q, DT)
    for joint, speed in (("front_right_leg", 1.0), ("rear_right_foot", 2.0)):
        i = robot.joint_index(joint)
        # The limit is active: the posture asks for 50 · dt · |error| >> v dt.
        assert abs(q_next[i] - q[i]) == pytest.approx(speed * DT, abs=LIMIT_TOL)


def test_a_coupling_beyond_the_velocity_limits_is_an_infeasible_step(robot):
    q = set_joints(robot, bent_configuration(robot), {"attach-board": 2.0})  # off by 1.5
    toe = PointTask("front_right_toe_link", relative_to="world_yaw_d", gain=1.0)
    toe.set_target(robot.frame_position(q, toe.frame, toe.relative_to))
    speeds = VelocityLimits({j: 0.5 for j in BOARD_COUPLING})
    controller = Controller(
        robot, [[toe]], [JointLimits(), speeds, Coupling(BOARD_COUPLING)], on_infeasible="hold"
    )
    q_next, info = controller.step(q, DT)
    np.testing.assert_array_equal(q_next, q)
    assert info.infeasible is not None and "Coupling" in info.infeasible


def test_prescribed_values_assigned_directly_are_checked_like_set_values():
    a = Prescribed(["base_vert", "base_roll"])
    a.values = [0, 0.5]  # ints and floats: kept as floats
    assert a.values.dtype == np.float64 and a.values.tolist() == [0.0, 0.5]
    for bad in ([0.1], [0.0, math.nan], "ab"):
        with pytest.raises(cq.InvalidInputError, match="need 2 finite values"):
            a.values = bad
    assert a.values.tolist() == [0.0, 0.5]  # unchanged by the refused ones


def test_prescribed_values_in_place_are_what_the_constraint_reads():
    a = Prescribed(["base_vert", "base_roll"])
    with pytest.raises(cq.InvalidInputError, match=r"set_values\(\) first"):
        a.values_in_place()
    a.set_values([0.3, -0.4])
    row = a.values_in_place()
    row[:] = [0.5, 0.6]
    np.testing.assert_array_equal(a.values, [0.5, 0.6])
    # A new set_values gives the constraint an array of its own again.
    a.set_values([0.1, 0.2])
    row[0] = 9.0
    np.testing.assert_array_equal(a.values, [0.1, 0.2])
