"""Level 0's curvature feedforward (``curvature_feedforward``): its kernels against
NumPy, and on a floating-base robot the feet held far closer than without it, for one
correction of level 0 at the first step (and after any step that leaves no miss to
use), the lower levels as they were."""

import numpy as np
import pytest
from conftest import QUADRUPED_FEET, quadruped_stack

import chester_qp as cq
from chester_qp.control.feedforward import miss_of_last_step, miss_taken_off, predicted_values

FEET = QUADRUPED_FEET
DT = 0.01
STEPS = 60


def test_miss_taken_off_is_numpys(rng):
    E, r = rng.normal(size=12), rng.normal(size=12)
    rows = np.array([1, 2, 3, 7, 8], dtype=np.int64)
    targets = (rng.normal(size=3), rng.normal(size=2))
    q = rng.normal(size=6)
    predicted, costs = rng.normal(size=5), rng.uniform(0.5, 2.0, size=5)
    values, out = np.empty(5), np.empty(12)
    assert miss_taken_off(E, rows, targets, q, q.copy(), predicted, costs, r, values, out)
    expected_values = E[rows] + np.concatenate(targets)
    expected = r.copy()
    expected[rows] -= costs * (expected_values - predicted)
    np.testing.assert_allclose(values, expected_values, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)
    # A miss given as W m itself (costs of size 0).
    assert miss_taken_off(E, rows, targets, q, q.copy(), predicted, np.zeros(0), r, values, out)
    expected = r.copy()
    expected[rows] -= predicted
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)
    # Another configuration than the last step's end, or no miss: r as it is.
    moved = q.copy()
    moved[3] += 1e-12
    for after, miss in ((moved, predicted), (np.zeros(0), np.zeros(0))):
        assert not miss_taken_off(E, rows, targets, q, after, miss, costs, r, values, out)
        np.testing.assert_array_equal(out, r)
        np.testing.assert_allclose(values, expected_values, rtol=0, atol=1e-15)


def test_predicted_values_are_numpys(rng):
    A, dq = rng.normal(size=(12, 6)), rng.normal(size=6)
    rows = np.array([0, 4, 5], dtype=np.int64)
    values, inverse = rng.normal(size=3), np.array([2.0, 0.0, 0.5])
    predicted = np.empty(3)
    predicted_values(values, A, rows, dq, inverse, predicted)
    np.testing.assert_allclose(predicted, values + (A[rows] @ dq) * inverse, rtol=1e-14, atol=1e-15)


def test_the_last_steps_miss_is_its_two_kernels_bit_for_bit(rng):
    # The prediction made at the next step from the last one's rows and change, then
    # taken off: the same numbers as predicted_values at the end of the last step and
    # miss_taken_off at the start of this one.
    E, r = rng.normal(size=12), rng.normal(size=12)
    rows = np.array([1, 2, 3, 7, 8], dtype=np.int64)
    targets = (rng.normal(size=3), rng.normal(size=2))
    q, A, dq = rng.normal(size=6), rng.normal(size=(12, 6)), rng.normal(size=6)
    costs = rng.uniform(0.5, 2.0, size=5)
    inverse = 1.0 / costs
    last_values = rng.normal(size=5)
    predicted, values, out = np.empty(5), last_values.copy(), np.empty(12)
    predicted_values(last_values, A, rows, dq, inverse, predicted)
    assert miss_taken_off(E, rows, targets, q, q.copy(), predicted, costs, r, values, out)
    fused_values, fused = last_values.copy(), np.empty(12)
    none = np.zeros(0)
    args = (E, rows, targets, q, q.copy(), A, dq, inverse, none, costs, r, fused_values, fused)
    assert miss_of_last_step(*args)
    np.testing.assert_array_equal(fused, out)
    np.testing.assert_array_equal(fused_values, values)
    # A carried miss (no rows): taken off as it is; no miss at all: r as it is.
    carried = rng.normal(size=5)
    rows_none = np.zeros((0, 0))
    assert miss_of_last_step(E, rows, targets, q, q.copy(), rows_none, none, inverse, carried,
                             none, r, fused_values, fused)  # fmt: skip
    expected = r.copy()
    expected[rows] -= carried
    np.testing.assert_array_equal(fused, expected)
    assert not miss_of_last_step(E, rows, targets, q, none, rows_none, none, inverse, none,
                                 costs, r, fused_values, fused)  # fmt: skip
    np.testing.assert_array_equal(fused, r)


def _run(robot, mode="hqp", steps=STEPS, disturb=None, retune=None, retime=None, **options):
    """Feet held at gain 100/s, the trunk swaying 3 cm at 1 Hz and rising 5 cm/s
    below them, the start posture last; per step the feet's largest distance from
    their goals, the trunk's from its goal, and the records. ``disturb``/``retune``:
    the step at which a hinge is moved from outside, or a foot's cost set again;
    ``retime``: the step taken at half the length."""
    q, feet, goals, trunk, posture, p0, r0 = quadruped_stack(robot)
    ctrl = cq.Controller(
        robot, [feet, [trunk], [posture]], [cq.JointLimits()], mode=mode, **options
    )
    w = 2 * np.pi
    feet_error, trunk_error, infos = [], [], []
    for k in range(1, steps + 1):
        t0, t1 = (k - 1) * DT, k * DT
        goal = p0 + [0.0, 0.03 * np.sin(w * t0), 0.05 * t0]
        velocity = np.array([0.0, 0.03 * w * np.cos(w * t1), 0.05])
        trunk.set_target(goal, r0, velocity=velocity)
        if k == disturb:
            q = q.copy()
            q[robot.joint_index("FR_calf_joint")] += 1e-4
        if k == retune:
            feet[0].cost = 2.0
        q, info = ctrl.step(q, DT / 2 if k == retime else DT)
        feet_error.append(
            max(np.linalg.norm(robot.frame_position(q, f) - g) for f, g in zip(FEET, goals))
        )
        at = p0 + [0.0, 0.03 * np.sin(w * t1), 0.05 * t1]
        trunk_error.append(np.linalg.norm(robot.frame_position(q, "trunk") - at))
        infos.append(info)
    return np.array(feet_error), np.array(trunk_error), infos


def _corrected(infos):
    return [k for k, info in enumerate(infos, start=1) if info.top_level_correction is not None]


def test_feet_held_far_closer_with_one_correction(quadruped):
    plain, trunk_plain, infos_plain = _run(quadruped)
    fed, trunk_fed, infos = _run(quadruped, curvature_feedforward=True)
    # Without it the feet end every step off by its curvature error (about 1e-5 m);
    # with it by how much that error changed from the step before (about 20 times
    # less under this swaying trunk).
    assert plain.max() > 1e-6
    assert fed.max() <= plain.max() / 10
    assert _corrected(infos_plain) == []
    assert _corrected(infos) == [1]  # the first step has no last miss to use
    # The trunk moves by about the feet's miss at most, which its gain takes back.
    np.testing.assert_allclose(trunk_fed, trunk_plain, rtol=0, atol=10 * plain.max())
    # The record's linear account is the step's own: its rows and wanted change.
    assert infos[-1].rows is not None


def test_weighted_mode_too(quadruped):
    plain, _, _ = _run(quadruped, mode="weighted", steps=30)
    fed, _, infos = _run(quadruped, mode="weighted", steps=30, curvature_feedforward=True)
    assert fed.max() <= plain.max() / 10
    assert _corrected(infos) == [1]


def test_a_step_with_no_miss_to_use_is_corrected(quadruped):
    plain, _, _ = _run(quadruped, steps=30)
    # A configuration moved from outside, a foot's cost set again, a step of another
    # length: that step's last miss is not this configuration's, of these costs, or of
    # a step this long (it grows with the step's square).
    for option in ("disturb", "retune", "retime"):
        fed, _, infos = _run(quadruped, steps=30, curvature_feedforward=True, **{option: 15})
        # (After the half step, the next is of another length again.)
        assert _corrected(infos) == ([1, 15, 16] if option == "retime" else [1, 15]), option
        assert fed.max() <= plain.max() / 10, option


def test_a_mink_task_in_level_0_is_refused_by_name(quadruped):
    import mink

    foot = mink.FrameTask("FR_foot", "body", position_cost=1.0, orientation_cost=0.0)
    with pytest.raises(cq.TaskDefinitionError, match="curvature_feedforward=False"):
        cq.Controller(quadruped, [[foot]], curvature_feedforward=True)


def test_off_by_default_checked_and_left_to_corrections(quadruped):
    _, _, infos = _run(quadruped, steps=3)
    assert _corrected(infos) == []
    with pytest.raises(cq.InvalidInputError, match="curvature_feedforward must be True or False"):
        _run(quadruped, steps=1, curvature_feedforward="yes")
    # With corrections after every step there is no miss left to feed forward.
    _, _, infos = _run(quadruped, steps=5, curvature_feedforward=True, top_level_corrections=1)
    assert _corrected(infos) == [1, 2, 3, 4, 5]
