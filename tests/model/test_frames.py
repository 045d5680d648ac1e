"""FrameBatch and FrameRequests: poses and Jacobians of many frames (bodies, sites,
points at an offset) in their references, and the robot's centre of mass, in one
compiled pass on every MuJoCo joint type (free, ball, hinge, slide), against MuJoCo's
own Jacobians (mj_jac, mj_jacSubtreeCom) and finite differences in the tangent space."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import random_configuration
from scipy.spatial.transform import Rotation

import chester_qp as cq
from chester_qp.model.frames import (
    FrameBatch,
    FramePoint,
    FrameRequests,
    frame_table,
    joint_chain,
    moving_dofs,
    resolve_frame,
)

# A floating base with a ball hip, a hinge knee, a slide shin and a hinge arm, and sites.
FLOATING = Path(__file__).parents[1] / "tasks" / "models" / "floating_leg.xml"
KERNEL_TOL = 1e-12  # the same formulas as MuJoCo's, rounded differently
FD_TOL = 1e-7  # central differences, h = 1e-6: truncation ~h², round-off ~1e-16/h


def _evaluate(batch: FrameBatch, model, data, q) -> tuple[np.ndarray, np.ndarray]:
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    positions, jacobians = batch.evaluate(data)
    return positions.copy(), jacobians.copy()


def _random_pairs(model, rng, n):
    """n (frame, reference) body pairs, references anywhere (not only ancestors)."""
    return rng.integers(1, model.nbody, n), rng.integers(0, model.nbody, n)


def _everything(batch: FrameBatch) -> dict[str, np.ndarray]:
    return {
        name: getattr(batch, name).copy()
        for name in ("positions", "rotations", "jacobians", "angular_jacobians")
    }


def _assert_same(compiled: FrameBatch, reference: FrameBatch, data) -> None:
    compiled.evaluate(data)
    reference.evaluate(data)
    ours, theirs = _everything(compiled), _everything(reference)
    for name in ours:
        np.testing.assert_allclose(ours[name], theirs[name], rtol=0, atol=KERNEL_TOL, err_msg=name)


def test_compiled_kernel_agrees_with_mujoco_body_jacobians(robot, rng):
    model = robot.mj_model
    data = mujoco.MjData(model)
    bodies, refs = _random_pairs(model, rng, 16)
    frames = [*bodies, 0]
    references = [*refs, 0]
    compiled = FrameBatch(model, frames, references, com=len(frames) - 1)
    reference = FrameBatch(model, frames, references, com=len(frames) - 1)
    assert compiled.compiled
    reference.compiled = False  # MuJoCo's mj_jac and mj_jacSubtreeCom
    for _ in range(50):
        data.qpos[:] = random_configuration(robot, rng)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        _assert_same(compiled, reference, data)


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


def test_a_frame_fixed_to_its_reference_has_no_columns(robot):
    model = robot.mj_model
    data = mujoco.MjData(model)
    toe = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "front_right_toe_link")
    batch = FrameBatch(model, [toe], [toe])
    p, J = _evaluate(batch, model, data, np.full(model.nq, 0.3))
    assert batch.compiled
    assert np.all(J == 0.0) and np.allclose(p, 0.0, atol=1e-15)


# -- every joint type, sites and offsets -------------------------------------------------


def _floating():
    model = mujoco.MjModel.from_xml_path(str(FLOATING))
    return model, mujoco.MjData(model)


def _tangent_configuration(model, rng, scale=1.0):
    """A configuration of ``model``: qpos0 moved by a random velocity (quaternions stay
    unit), hinges and slides within their limits."""
    q = model.qpos0.copy()
    mujoco.mj_integratePos(model, q, scale * rng.normal(size=model.nv), 1.0)
    limited = model.jnt_limited.astype(bool)
    for j in np.flatnonzero(limited):
        lo, hi = model.jnt_range[j]
        q[model.jnt_qposadr[j]] = rng.uniform(lo, hi)
    return q


def _moved(model, q, v):
    """``q`` moved by the tangent vector ``v`` (``mj_integratePos``)."""
    out = q.copy()
    mujoco.mj_integratePos(model, out, v, 1.0)
    return out


def _frame_cases(model):
    """Frames (bodies, sites, a point at an offset) and references (the world, bodies,
    sites, a point at an offset with a rotation) on the floating model."""
    named = [resolve_frame(model, n) for n in ("toe", "hand", "imu", "calf", "thigh", "base")]
    named.append(resolve_frame(model, "shin", offset=[0.02, -0.01, 0.05]))
    named.append(
        FramePoint.of(3, [0.1, 0.0, -0.1], Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix())
    )
    frames, references = [], []
    for frame in named:
        for ref in [FramePoint(0), *named]:
            frames.append(frame)
            references.append(ref)
    return frames, references


@pytest.mark.parametrize("with_com", [False, True])
def test_compiled_kernel_agrees_with_mj_jac_on_free_ball_hinge_and_slide(rng, with_com):
    model, data = _floating()
    frames, references = _frame_cases(model)
    com = None
    if with_com:
        com = 5
        frames.insert(com, FramePoint(0))
        references.insert(com, FramePoint(0))
    compiled = FrameBatch(model, frames, references, com=com)
    reference = FrameBatch(model, frames, references, com=com)
    reference.compiled = False
    for _ in range(30):
        data.qpos[:] = _tangent_configuration(model, rng, scale=2.0)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        _assert_same(compiled, reference, data)


def test_poses_are_mujocos_own_site_and_body_poses(rng):
    model, data = _floating()
    batch = FrameBatch(model, [resolve_frame(model, "toe"), 4], [resolve_frame(model, "imu"), 0])
    for _ in range(10):
        data.qpos[:] = _tangent_configuration(model, rng)
        mujoco.mj_kinematics(model, data)
        batch.evaluate(data)
        toe, imu = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("toe", "imu"))
        R_imu = data.site_xmat[imu].reshape(3, 3)
        expected = R_imu.T @ (data.site_xpos[toe] - data.site_xpos[imu])
        np.testing.assert_allclose(batch.positions[0], expected, atol=KERNEL_TOL, rtol=0)
        R = R_imu.T @ data.site_xmat[toe].reshape(3, 3)
        np.testing.assert_allclose(batch.rotations[0], R, atol=KERNEL_TOL, rtol=0)
        np.testing.assert_allclose(batch.positions[1], data.xpos[4], atol=KERNEL_TOL, rtol=0)
        np.testing.assert_allclose(
            batch.rotations[1], data.xmat[4].reshape(3, 3), atol=KERNEL_TOL, rtol=0
        )


def test_jacobians_are_derivatives_in_the_tangent_space(rng):
    """J v = d p/dε and J_ω v = the angular velocity of R relative to the reference, in
    the reference's axes (R(+h) R(−h)ᵀ = exp(2h [J_ω v]×)), along q(ε) = q ⊕ ε v."""
    model, data = _floating()
    frames, references = _frame_cases(model)
    batch = FrameBatch(model, frames, references)

    def poses(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        batch.evaluate(data)
        return batch.positions.copy(), batch.rotations.copy()

    h = 1e-6
    for _ in range(5):
        q = _tangent_configuration(model, rng)
        poses(q)
        J, Jw = batch.jacobians.copy(), batch.angular_jacobians.copy()
        for i in range(model.nv):
            step = np.zeros(model.nv)
            step[i] = h
            (p_plus, R_plus), (p_minus, R_minus) = (
                poses(_moved(model, q, step)),
                poses(_moved(model, q, -step)),
            )
            np.testing.assert_allclose(J[:, :, i], (p_plus - p_minus) / (2 * h), atol=FD_TOL)
            turn = Rotation.from_matrix(R_plus @ np.transpose(R_minus, (0, 2, 1))).as_rotvec()
            np.testing.assert_allclose(Jw[:, :, i], turn / (2 * h), atol=FD_TOL)


def test_ball_and_free_joints_are_on_the_compiled_path():
    model, _ = _floating()
    requests = FrameRequests(model)
    requests.add(resolve_frame(model, "toe"), resolve_frame(model, "hand"))
    requests.add_com()
    requests.build()
    assert requests.batch is not None and requests.batch.compiled
    assert not requests.needs_com  # mj_kinematics is enough


def test_the_centre_of_mass_needs_only_the_forward_kinematics(rng):
    model, data = _floating()
    requests = FrameRequests(model)
    index = requests.add_com()
    requests.build()
    for _ in range(10):
        q = _tangent_configuration(model, rng, scale=2.0)
        fresh = mujoco.MjData(model)  # no mj_comPos has run on it
        fresh.qpos[:] = q
        mujoco.mj_kinematics(model, fresh)
        requests.evaluate(fresh)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jac = np.zeros((3, model.nv))
        mujoco.mj_jacSubtreeCom(model, data, jac, 1)
        np.testing.assert_allclose(
            requests.positions[index], data.subtree_com[1], atol=KERNEL_TOL, rtol=0
        )
        np.testing.assert_allclose(requests.jacobians[index], jac, atol=KERNEL_TOL, rtol=0)
        np.testing.assert_array_equal(requests.rotations[index], np.eye(3))
        np.testing.assert_array_equal(requests.angular_jacobians[index], 0.0)


def test_centre_of_mass_of_chester_agrees_with_mujoco(robot, rng):
    model = robot.mj_model
    data = mujoco.MjData(model)
    compiled = FrameBatch(model, [0], [0], com=0)
    reference = FrameBatch(model, [0], [0], com=0)
    reference.compiled = False
    for _ in range(20):
        data.qpos[:] = random_configuration(robot, rng)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        _assert_same(compiled, reference, data)


def test_requests_share_equal_frames_and_apply_offsets(rng):
    model, data = _floating()
    requests = FrameRequests(model)
    toe = resolve_frame(model, "toe")
    first = requests.add(toe, None)
    assert requests.add(toe, 0) == first  # None and 0 are both the world
    shifted = requests.add(toe, 0, offset=[0.0, 0.0, 0.1])
    assert shifted != first
    body = requests.add(2, 0)
    requests.build()
    with pytest.raises(RuntimeError, match="after build"):
        requests.add(2, 0)
    data.qpos[:] = _tangent_configuration(model, rng)
    mujoco.mj_kinematics(model, data)
    requests.evaluate(data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "toe")
    R_site = data.site_xmat[site].reshape(3, 3)
    # The offset is a point of the frame, in the frame's own axes.
    np.testing.assert_allclose(
        requests.positions[shifted], data.site_xpos[site] + R_site @ [0, 0, 0.1], atol=1e-14
    )
    np.testing.assert_allclose(requests.positions[body], data.xpos[2], atol=1e-15)


def test_a_frame_name_is_a_body_or_a_site():
    model, _ = _floating()
    assert resolve_frame(model, "calf") == FramePoint(3)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "toe")
    toe = resolve_frame(model, "toe")
    assert toe.body == model.site_bodyid[site]
    np.testing.assert_allclose(toe.offset, model.site_pos[site], atol=0)
    with pytest.raises(cq.UnknownNameError, match=r"unknown frame 'tow'; did you mean 'toe'"):
        resolve_frame(model, "tow")


def test_moving_dofs_are_those_of_one_chain_and_not_both():
    model, _ = _floating()
    toe, hand = (resolve_frame(model, n).body for n in ("toe", "hand"))
    # The free joint (dofs 0-5) moves both: the hip, knee, slide and shoulder remain.
    assert moving_dofs(model, toe, hand) == [6, 7, 8, 9, 10, 11]
    assert moving_dofs(model, toe) == list(range(11))
    assert moving_dofs(model, hand, toe) == moving_dofs(model, toe, hand)


def test_frames_are_named_as_the_robot_names_them():
    """Unnamed bodies and sites, and a site named like a body, get the names
    cq.Robot gives them (body{i}, site{i}, name_1): tasks resolve the same names."""
    model = mujoco.MjModel.from_xml_string(
        """
        <mujoco><worldbody>
          <body name="arm"><joint type="hinge"/><geom size="0.1" mass="1"/>
            <site name="arm" pos="0 0 0.1"/><site pos="0.1 0 0" quat="0 1 0 0"/>
            <body pos="0 0 0.5"><joint type="hinge"/><geom size="0.1" mass="1"/></body>
          </body>
        </worldbody></mujoco>
        """
    )
    robot = cq.Robot(model)
    table = frame_table(model)
    assert sorted(robot.frame_names) == sorted(n for n in table if n != "world")
    assert {"arm", "arm_1", "site1", "body2"} <= set(table)
    for name in robot.frame_names:
        body, position, rotation = robot.frame_body(name)
        frame = resolve_frame(model, name)
        assert frame.body == body
        np.testing.assert_allclose(frame.offset, position, atol=1e-15)
        np.testing.assert_allclose(np.reshape(frame.rotation, (3, 3)), rotation, atol=1e-15)


def test_position_only_frames_give_the_same_positions_and_jacobians(rng):
    """Frames asked for without their orientation skip the rotation and angular rows
    (left at zero) and give exactly the positions and position Jacobians of the full
    evaluation, on every joint type and reference kind."""
    model, data = _floating()
    frames, references = _frame_cases(model)
    full = FrameBatch(model, frames, references)
    positions_only = FrameBatch(model, frames, references, oriented=[False] * len(frames))
    for _ in range(10):
        data.qpos[:] = _tangent_configuration(model, rng, scale=2.0)
        mujoco.mj_kinematics(model, data)
        full.evaluate(data)
        positions_only.evaluate(data)
        np.testing.assert_array_equal(positions_only.positions, full.positions)
        np.testing.assert_array_equal(positions_only.jacobians, full.jacobians)
        assert not positions_only.rotations.any() and not positions_only.angular_jacobians.any()


def test_a_frame_asked_for_with_and_without_orientation_gets_it():
    model, data = _floating()
    requests = FrameRequests(model)
    toe = resolve_frame(model, "toe")
    point = requests.add(toe, 0, orientation=False)
    calf = requests.add(resolve_frame(model, "calf"), 0, orientation=False)
    assert requests.add(toe, 0) == point  # a frame task on the same frame
    requests.build()
    mujoco.mj_kinematics(model, data)
    requests.evaluate(data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "toe")
    np.testing.assert_allclose(
        requests.rotations[point], data.site_xmat[site].reshape(3, 3), atol=1e-14
    )
    assert not requests.rotations[calf].any()


def test_a_bodys_joint_chain_is_its_walk_to_the_world_and_a_set_of_its_own(robot):
    from chester_qp.model.frames import joint_chain

    model = robot.mj_model
    for body in range(model.nbody):
        walked, b = set(), body
        while b > 0:
            start = int(model.body_dofadr[b])
            walked.update(range(start, start + int(model.body_dofnum[b])))
            b = int(model.body_parentid[b])
        assert joint_chain(model, body) == walked, body
    chain = joint_chain(model, model.nbody - 1)
    chain.add(-1)  # the caller's to change: the next answer is not
    assert -1 not in joint_chain(model, model.nbody - 1)
    assert joint_chain(model, 0) == set()  # the world: no joint above it
