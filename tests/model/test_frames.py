"""FrameBatch: relative positions and Jacobians of many frames at once, compiled on
hinge and slide joints, through MuJoCo's body Jacobians on ball and free joints."""

import mujoco
import numpy as np
from conftest import random_configuration

from chester_qp.model.frames import FrameBatch, joint_chain


def _evaluate(batch: FrameBatch, model, data, q) -> tuple[np.ndarray, np.ndarray]:
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    positions, jacobians = batch.evaluate(data)
    return positions.copy(), jacobians.copy()


def _random_pairs(model, rng, n):
    """n (frame, reference) body pairs, references anywhere (not only ancestors)."""
    return rng.integers(1, model.nbody, n), rng.integers(0, model.nbody, n)


def test_compiled_kernel_agrees_with_mujoco_body_jacobians(robot, rng):
    # Tolerance 1e-12: the same formula, rounded differently.
    model = robot.mj_model
    data = mujoco.MjData(model)
    bodies, refs = _random_pairs(model, rng, 16)
    compiled = FrameBatch(model, bodies, refs)
    reference = FrameBatch(model, bodies, refs)
    assert compiled.compiled
    reference.compiled = False  # MuJoCo's mj_jacBody path
    for _ in range(50):
        q = random_configuration(robot, rng)
        p1, J1 = _evaluate(compiled, model, data, q)
        p2, J2 = _evaluate(reference, model, data, q)
        np.testing.assert_allclose(p1, p2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(J1, J2, rtol=0, atol=1e-12)


def test_positions_are_in_the_reference_frame(robot, rng):
    model = robot.mj_model
    data = mujoco.MjData(model)
    bodies, refs = _random_pairs(model, rng, 8)
    batch = FrameBatch(model, bodies, refs)
    p, _ = _evaluate(batch, model, data, random_configuration(robot, rng))
    for i, (f, r) in enumerate(zip(bodies, refs)):
        R = data.xmat[r].reshape(3, 3)
        np.testing.assert_allclose(p[i], R.T @ (data.xpos[f] - data.xpos[r]), atol=1e-14)


def test_compiled_jacobians_match_finite_differences(robot, rng):
    # Central differences with h = 1e-6: truncation about h² ≈ 1e-12, round-off about
    # 1e-16/h ≈ 1e-10; tolerance 1e-7.
    model = robot.mj_model
    data = mujoco.MjData(model)
    bodies, refs = _random_pairs(model, rng, 12)
    batch = FrameBatch(model, bodies, refs)
    q = random_configuration(robot, rng)
    _, J = _evaluate(batch, model, data, q)
    h = 1e-6
    for j in range(model.nv):
        dq = np.zeros(model.nq)
        dq[j] = h
        plus, _ = _evaluate(batch, model, data, q + dq)
        minus, _ = _evaluate(batch, model, data, q - dq)
        np.testing.assert_allclose(J[:, :, j], (plus - minus) / (2 * h), rtol=0, atol=1e-7)


def test_joints_shared_by_frame_and_reference_have_zero_columns(robot):
    model = robot.mj_model
    data = mujoco.MjData(model)
    toe = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "front_right_toe_link")
    ref = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "world_yaw_d")
    batch = FrameBatch(model, [toe], [ref])
    _, J = _evaluate(batch, model, data, np.full(model.nq, 0.3))
    shared = sorted(joint_chain(model, ref))
    assert shared, "world_yaw_d sits below the world joints"
    assert np.all(J[0][:, shared] == 0.0)
    below = sorted(joint_chain(model, toe) - joint_chain(model, ref))
    assert np.all(np.abs(J[0][:, below]).sum(axis=0) > 0)


BALL_AND_FREE = """
<mujoco>
  <worldbody>
    <body name="floating">
      <freejoint/>
      <geom type="box" size=".1 .1 .1"/>
      <body name="upper" pos="0 0 -.1">
        <joint name="hip" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0 -.2" size=".02"/>
        <body name="lower" pos="0 0 -.2">
          <joint name="knee" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 .05 0 -.2" size=".02"/>
          <body name="toe" pos=".05 0 -.2"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_ball_and_free_joints_go_through_mujoco_jacobians():
    # Jacobians are w.r.t. velocities (nv) while q holds quaternions (nq): the finite
    # difference integrates a velocity step. Central, h = 1e-6; tolerance 1e-7.
    model = mujoco.MjModel.from_xml_string(BALL_AND_FREE)
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("toe", "upper")]
    batch = FrameBatch(model, [ids[0], ids[0]], [0, ids[1]])
    assert not batch.compiled
    rng = np.random.default_rng(3)
    q = model.qpos0.copy()
    mujoco.mj_integratePos(model, q, rng.normal(size=model.nv), 1.0)
    _, J = _evaluate(batch, model, data, q)
    h = 1e-6
    for j in range(model.nv):
        ends = []
        for sign in (1, -1):
            qs = q.copy()
            v = np.zeros(model.nv)
            v[j] = sign * h
            mujoco.mj_integratePos(model, qs, v, 1.0)
            ends.append(_evaluate(batch, model, data, qs)[0])
        np.testing.assert_allclose(J[:, :, j], (ends[0] - ends[1]) / (2 * h), atol=1e-7)


def test_a_frame_fixed_to_its_reference_has_no_columns(robot):
    model = robot.mj_model
    data = mujoco.MjData(model)
    toe = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "front_right_toe_link")
    batch = FrameBatch(model, [toe], [toe])
    p, J = _evaluate(batch, model, data, np.full(model.nq, 0.3))
    assert batch.compiled
    assert np.all(J == 0.0) and np.allclose(p, 0.0, atol=1e-15)
