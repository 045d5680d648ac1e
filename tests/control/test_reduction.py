"""The reduction of a step: with nothing fixed or coupled, the stack's own rows are the
problem (nothing copied), and no solver writes them."""

import mink
import numpy as np
import pytest
from conftest import QUADRUPED_FEET

import chester_qp as cq
from chester_qp.control.reduction import Reduction

FEET = QUADRUPED_FEET
DT = 0.01


def _problem(robot, constraints, rng):
    reduction = Reduction(robot, constraints)
    q = robot.q_keyframe("stand")
    q, dq_fixed, problem = reduction.start(q, DT, False, False, False)
    assert problem is None
    A = rng.normal(size=(7, robot.nv))
    A[rng.random(A.shape) < 0.3] = 0.0
    r = rng.normal(size=7)
    configuration = mink.Configuration(robot.mj_model)
    configuration.update(q)
    return reduction, q, dq_fixed, A, r, configuration


def test_nothing_fixed_or_coupled_hands_on_the_rows_themselves(quadruped, rng):
    reduction, q, dq_fixed, A, r, conf = _problem(quadruped, [cq.JointLimits()], rng)
    known, M, b, (C, lower, upper) = reduction.reduce(A, r, q, dq_fixed, DT, conf)
    assert M is A and b is r
    assert not known.any()
    # One row per limited joint, its bounds the joint's limits less its value.
    assert np.all(np.count_nonzero(C, axis=1) == 1)
    coordinates = reduction.dofs.qpos[np.argmax(C != 0, axis=1)]
    np.testing.assert_array_equal(lower, quadruped.lower[coordinates] - q[coordinates])
    np.testing.assert_array_equal(upper, quadruped.upper[coordinates] - q[coordinates])


def test_a_whole_reductions_step_is_y_on_the_manifold(quadruped, rng):
    reduction, q, dq_fixed, A, r, conf = _problem(quadruped, [cq.JointLimits()], rng)
    known, *_ = reduction.reduce(A, r, q, dq_fixed, DT, conf)
    y = 1e-3 * rng.normal(size=reduction.unknowns)
    dq, q_next = reduction.finish(q, known, y)
    np.testing.assert_array_equal(dq, y)
    assert dq is not y  # the step's own
    np.testing.assert_array_equal(q_next, quadruped.integrate(q, y))


def test_a_lock_reduces_to_new_arrays_of_the_free_columns(quadruped, rng):
    lock = cq.JointLock(["FR_calf_joint"])
    reduction, q, dq_fixed, A, r, conf = _problem(quadruped, [cq.JointLimits(), lock], rng)
    _, M, b, _ = reduction.reduce(A, r, q, dq_fixed, DT, conf)
    assert M is not A and b is not r
    np.testing.assert_array_equal(M, A[:, reduction.free])
    np.testing.assert_array_equal(b, r)  # the lock's change is zero


def _stack(robot, q, bounded):
    feet = [cq.PointTask(foot, gain=20.0) for foot in FEET]
    for foot in feet:
        foot.set_target(robot.frame_pose(q, foot.frame)[0])
    trunk = cq.FrameTask("trunk", gain=5.0)
    p, R = robot.frame_pose(q, "trunk")
    trunk.set_target(p + [0.02, 0.0, 0.05], R)
    posture = cq.PostureTask({"FR_thigh_joint": 0.8, "RL_calf_joint": -1.2}, gain=2.0, cost=1e-2)
    levels = [feet, [trunk], [posture]]
    if bounded:  # an inequality task in a level: its rows go to the QP as bounds too
        floor = cq.PointTask("FL_foot", axes="z", gain=10.0, name="FL_floor")
        floor.set_bounds(lower=robot.frame_pose(q, "FL_foot")[0][2] + 0.01)
        levels[1].append(floor)
    return levels


@pytest.mark.parametrize("mode", ["hqp", "weighted"])
@pytest.mark.parametrize("solver", ["daqp", "osqp", "proxqp", "quadprog"])
@pytest.mark.parametrize("speed", [False, True])
@pytest.mark.parametrize("bounded", [False, True])
def test_no_solver_writes_the_rows_it_is_handed(quadruped, mode, solver, speed, bounded):
    # The same step's rows with nothing fixed (the solvers get the stack's own arrays)
    # and with a lock (they get copies): the record's rows after the solve must agree
    # to the bit, or a solver wrote into them.
    q = quadruped.q_keyframe("stand")
    extra = [cq.VelocityLimits({"FL_hip_joint": 3.0})] if speed else []
    rows = []
    for lock in ([], [cq.JointLock(["RR_calf_joint"])]):
        constraints = [cq.JointLimits(), *extra, *lock]
        stack = _stack(quadruped, q, bounded)
        ctrl = cq.Controller(quadruped, stack, constraints, mode=mode, solver=solver)
        _, info = ctrl.step(q, DT)
        rows.append(info.details.rows)
    for whole, locked in zip(rows[0][:3], rows[1][:3]):
        assert whole.shape == locked.shape
    np.testing.assert_array_equal(rows[0].J, rows[1].J)
    np.testing.assert_array_equal(rows[0].r, rows[1].r)
