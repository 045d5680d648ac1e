"""Inequality tasks on a robot: a bounded point or posture at a chosen level, kept
against the levels below, violations reported per level, and the weighted and dls
modes."""

import mink
import numpy as np
import pytest

import chester_qp as cq

DT = 0.01
KEEP_TOL = 1e-9  # a kept bound, at DAQP's primal tolerance and round-off (m or rad)


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


def _controllers(sc, mode, extra_level1=()):
    """A controller of the skate's stack (with ``extra_level1`` in its level 1)."""
    levels = [
        [s.task for s in sc.task_specs if s.level == 0],
        [s.task for s in sc.task_specs if s.level == 1] + list(extra_level1),
    ]
    prescribed = cq.Prescribed(sc.prescribed_joints)
    constraints = [cq.JointLimits(), cq.JointLock(sc.locked), prescribed, *sc.couplings]
    ctrl = cq.Controller(sc.robot, levels, constraints, mode=mode, damping=[2e-4, 1e-6])
    return ctrl, prescribed


def _run(sc, mode, extra_level1=(), steps=60, also=None):
    """The skate stepped ``steps`` (every step also given, from the same ``q`` and
    targets, to the controller ``also``): every step's record, and ``also``'s."""
    ctrl, prescribed = _controllers(sc, mode, extra_level1)
    q, infos, others = sc.q_start.copy(), [], []
    for k in range(steps):
        values = sc.prescribed_values((k + 1) * DT, q)
        prescribed.set_values(values)
        sc.set_targets(k * DT, (k + 1) * DT)
        if also is not None:
            also[1].set_values(values)
            others.append(also[0].step(q, DT)[1])
        q, info = ctrl.step(q, DT)
        infos.append(info)
    return infos, others


def test_a_bounded_joint_above_a_posture_that_wants_it_beyond_the_bound(skate):
    # Level 1's elbow-down posture drives rear_right_foot toward -π/2; a band on the
    # joint at level 0 keeps it above -0.5 rad: the joint stops on the band.
    band = cq.PostureTask({"rear_right_foot": -0.25}, gain=20.0, lower=-0.5, name="band")
    posture = cq.PostureTask({"rear_right_foot": -1.5707963}, gain=10.0, name="down")
    sc = skate
    robot = sc.robot
    levels = [[band], [posture]]
    for mode in ("hqp",):
        ctrl = cq.Controller(robot, levels, [cq.JointLimits()], mode=mode)
        q = np.zeros(robot.nq)
        at = robot.joint_index("rear_right_foot")
        values = []
        for _ in range(300):
            q, info = ctrl.step(q, DT)
            values.append(q[at])
        assert min(values) >= -0.5 - KEEP_TOL
        assert values[-1] == pytest.approx(-0.5, abs=1e-6)
        assert info.active_bounds == [["band[0]"], []]
        assert info.bound_violations == [{}, {}]
        # A task that only bounds has no residual of its own to report.
        assert "band" not in info.task_residuals and "down" in info.task_residuals


def test_an_unreachable_bound_is_violated_by_what_the_levels_above_leave(skate):
    # The right toes track their ellipse at level 0; a bound at level 1 wants the
    # front right toe 20 cm higher than it ever is: level 1 accepts the violation,
    # reports it, and level 0's tracking is what it is without the bound.
    sc = skate
    high = cq.PointTask(
        "front_right_toe_link",
        relative_to="world_yaw_d",
        axes="z",
        lower=0.5,
        gain=20.0,
        name="too_high",
    )
    sc = sc.copy()  # both controllers hold its tasks: one set of targets per step
    bounded = _controllers(sc, "hqp", [high])
    plain, stepped = _run(sc, "hqp", steps=100, also=bounded)
    violated = [info.bound_violations[1].get("too_high[0]", 0.0) for info in stepped]
    assert all(v > 0 for v in violated)
    assert all(info.bound_violations[0] == {} for info in stepped)
    # Level 0 gets the same from the same step: the bound below does not disturb it.
    # (Near the straight-leg start, level 0 hands its weak directions down at a price,
    # as to any level below: there the bound may change its residual by a few µm; from
    # the first half-second on, the legs are bent and nothing is handed down.)
    for a, b in zip(plain[50:], stepped[50:]):
        assert b.level_residuals[0] == pytest.approx(a.level_residuals[0], abs=1e-12)


def test_weighted_penalises_and_dls_refuses(skate):
    sc = skate
    high = cq.PointTask(
        "front_right_toe_link",
        relative_to="world_yaw_d",
        axes="z",
        lower=0.5,
        gain=20.0,
        name="too_high",
    )
    infos, _ = _run(sc.copy(), "weighted", [high], steps=20)
    assert all(info.bound_violations[1]["too_high[0]"] > 0 for info in infos)
    levels = [[s.task for s in sc.task_specs if s.level == 0], [high]]
    with pytest.raises(cq.TaskDefinitionError, match="dls"):
        cq.Controller(sc.robot, levels, mode="dls")


def test_bounds_are_checked_when_set():
    task = cq.PointTask("front_right_toe_link", axes="xz")
    with pytest.raises(cq.InvalidInputError, match="lower bound above upper"):
        task.set_bounds(lower=[0.0, 1.0], upper=[1.0, 0.5])
    with pytest.raises(cq.InvalidInputError, match="1 or 2 numbers"):
        task.set_bounds(lower=[0.0, 1.0, 2.0])
    with pytest.raises(cq.InvalidInputError, match="not NaN"):
        task.set_bounds(upper=float("nan"))
    with pytest.raises(cq.TaskDefinitionError, match="needs a bound"):
        task.set_bounds(track=False)
    with pytest.raises(cq.TaskDefinitionError, match="gain > 0"):
        cq.PointTask("front_right_toe_link", axes="z", gain=0.0, lower=0.0)
    bounded = cq.PointTask("front_right_toe_link", axes="z", gain=1.0, lower=0.0)
    with pytest.raises(cq.TaskDefinitionError, match="gain > 0"):
        bounded.gain = 0.0
    assert bounded.missing_target() is None and not bounded.tracks
    both = cq.PointTask("front_right_toe_link", axes="z", lower=0.0, track=True)
    assert both.missing_target() is not None  # tracks: needs its target
    with pytest.raises(cq.TaskDefinitionError, match="ball or free"):
        cq.PostureTask({"root": [0, 0, 0, 1, 0, 0, 0]}, lower=0.0)


def test_mink_cannot_take_a_bounded_task_as_an_objective():
    task = cq.PointTask("front_right_toe_link", axes="z", gain=1.0, lower=0.0)
    task.set_dt(0.01)
    configuration = mink.Configuration(cq.Chester().mj_model)
    with pytest.raises(cq.TaskDefinitionError, match="no inequality tasks"):
        task.compute_qp_objective(configuration)
