"""The step's forward kinematics: what it runs and what it leaves out."""

import mink
import mujoco
import numpy as np
import pytest

from chester_qp.control import kinematics
from chester_qp.control.kinematics import KinematicsUpdate

# Two hinges tied by an equality constraint (a mimic joint, as a gripper's fingers).
TIED = """
<mujoco>
  <worldbody>
    <body><joint name="a" axis="0 0 1"/><geom size=".1" pos=".2 0 0"/>
      <body pos=".4 0 0"><joint name="b" axis="0 0 1"/><geom size=".1" pos=".2 0 0"/></body>
    </body>
  </worldbody>
  <equality><joint joint1="a" joint2="b"/></equality>
</mujoco>
"""


@pytest.mark.parametrize("needs_constraints", [False, True])
def test_the_equality_rows_are_made_only_when_something_reads_them(needs_constraints):
    configuration = mink.Configuration(mujoco.MjModel.from_xml_string(TIED))
    data = configuration.data
    mujoco.mj_resetData(configuration.model, data)  # mink's own update made the rows
    update = KinematicsUpdate(configuration, False, needs_constraints)
    q = np.array([0.3, -0.2])
    update(q)
    assert (data.nefc > 0) == needs_constraints
    # The frames are those of the full update either way.
    reference = mink.Configuration(configuration.model)
    reference.update(q)
    np.testing.assert_array_equal(data.xpos, reference.data.xpos)
    np.testing.assert_array_equal(data.xmat, reference.data.xmat)


@pytest.mark.parametrize("native", [True, False])
def test_the_compiled_call_and_the_bindings_give_the_same_poses(
    quadruped, rng, monkeypatch, native
):
    # MuJoCo's mj_kinematics from compiled code (model.native) where the library can be
    # had, else the bindings': the same function on the same data, byte for byte, on
    # a free trunk and a ball-jointed tail.
    if not native:
        monkeypatch.setattr(kinematics, "function_address", lambda name: 0)
    configuration = mink.Configuration(quadruped.mj_model)
    update = KinematicsUpdate(configuration, False)
    reference = mujoco.MjData(quadruped.mj_model)
    for _ in range(5):
        q = quadruped.q_keyframe("stand")
        mujoco.mj_integratePos(quadruped.mj_model, q, 0.3 * rng.normal(size=quadruped.nv), 1.0)
        update(q)
        reference.qpos[:] = q
        mujoco.mj_kinematics(quadruped.mj_model, reference)
        for name in ("qpos", "xpos", "xmat", "xanchor", "xaxis", "xipos", "site_xpos"):
            assert getattr(configuration.data, name).tobytes() == getattr(reference, name).tobytes()
