"""The rows a dls step reads: ``TaskStack.evaluate_into`` writes into the caller's
arrays what ``evaluate_errors`` returns, step after step into the same arrays."""

import mink
import numpy as np
from conftest import bent_configuration

import chester_qp as cq
from chester_qp.control.stack import TaskStack
from chester_qp.tasks import PointTask, PostureTask

REFERENCE = "world_yaw_d"  # the skate's reference frame


def test_evaluate_into_equals_evaluate_errors(robot):
    toes = [
        PointTask("front_left_toe_link", REFERENCE, "xz", gain=20.0),
        PointTask("front_right_toe_link", REFERENCE, "xyz", gain=20.0),
    ]
    posture = PostureTask({f"{leg}_foot": -1.2 for leg in cq.Chester.LEGS}, gain=10.0)
    stack = TaskStack([toes, [posture]], robot.mj_model)
    A = np.zeros((stack.rows, stack.nv))
    r, E = np.empty(stack.rows), np.empty(stack.rows)
    q = bent_configuration(robot)
    for step in range(3):  # the same arrays, re-zeroed as report_step leaves them
        q = q + 0.05 * step
        for toe in toes:
            toe.set_target(robot.frame_position(q, toe.frame, REFERENCE) + 0.01)
        configuration = mink.Configuration(robot.mj_model, q)
        A_new, r_new, E_new = stack.evaluate_errors(configuration, 0.01, True)
        A[:] = 0.0
        stack.evaluate_into(configuration, 0.01, True, A, r, E)
        # The same evaluation, so the same numbers to the last bit.
        np.testing.assert_array_equal(A, A_new)
        np.testing.assert_array_equal(r, r_new)
        np.testing.assert_array_equal(E, E_new)
        assert np.abs(r).max() > 0.0  # the rows are not trivially zero
