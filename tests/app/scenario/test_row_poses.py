"""A batch's rows posed in one compiled call: the same rows, the same bytes, as posed
one by one through the bindings."""

import numpy as np
import pytest

from chester_qp.app.scenario import row_poses
from chester_qp.app.scenario.row_poses import RowPoses


def _posed(robot, q, own, start, bodies, monkeypatch, compiled):
    if not compiled:
        monkeypatch.setattr(row_poses, "kinematics_function", lambda: None)
    poses = RowPoses(robot.mj_model, len(own), bodies, len(q), 3)
    poses.centres[:] = poses.axes[:] = 0.0  # the rows left unposed, alike in both
    poses.own[:] = own
    poses.pose_own(start, len(own), q)
    monkeypatch.undo()
    return poses


@pytest.mark.parametrize("bodies", [True, False])
def test_the_compiled_loop_poses_what_the_bindings_pose(robot, rng, monkeypatch, bodies):
    q = rng.uniform(-1.0, 1.0, (20, robot.mj_model.nq))
    own = rng.random(8) < 0.6
    compiled = _posed(robot, q, own, 7, bodies, monkeypatch, True)
    alone = _posed(robot, q, own, 7, bodies, monkeypatch, False)
    for name in ("xpos", "xmat", "centres", "axes"):
        a, b = getattr(compiled, name), getattr(alone, name)
        assert a.tobytes() == b.tobytes(), name
    np.testing.assert_array_equal(compiled.posed, alone.posed)
    # Rows 7 … 14 of the run: the clearance's rows among them (every 3rd) were posed
    # where the batch names them, and only there.
    expected = np.zeros_like(alone.posed)
    for k in np.flatnonzero(own):
        if (7 + k) % 3 == 0:
            expected[(7 + k) // 3] = True
    np.testing.assert_array_equal(compiled.posed, expected)
    if bodies:
        assert np.all(compiled.xpos[~own] == 0.0)
        assert np.any(compiled.xpos[own] != 0.0)
