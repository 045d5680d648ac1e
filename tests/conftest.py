"""Shared fixtures: one Chester per test session (loading it takes a few ms, but tests
that step controllers reuse it so that MuJoCo scratch data is warmed)."""

from pathlib import Path

import numpy as np
import pytest

import chester_qp as cq
from chester_qp.model.resources import registry_robots


@pytest.fixture(scope="session")
def robot() -> cq.Chester:
    return cq.Chester()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def random_configuration(robot: cq.Robot, rng: np.random.Generator) -> np.ndarray:
    """A configuration drawn uniformly within the limits (world joints within ±2)."""
    lower = np.maximum(robot.lower, -2.0)
    upper = np.minimum(robot.upper, 2.0)
    return rng.uniform(lower, upper)


# -- robots users bring ------------------------------------------------------------------


#: example-robot-data's robots (URDFs of Go1, Panda, UR5, …), or None where it is not
#: installed; tests that load them are marked :data:`needs_example_robot_data`.
EXAMPLE_ROBOTS = registry_robots()
needs_example_robot_data = pytest.mark.skipif(
    EXAMPLE_ROBOTS is None,
    reason="example-robot-data is not installed (pip install -e '.[test]' installs it)",
)


# -- shared scenery for the controller tests --------------------------------------------

# The 7 joints of the world and the base, which the skate prescribes.
WORLD_BASE = [
    "world_horiz", "world_vert", "world_y", "world_yaw", "base_vert", "base_roll", "base_pitch",
]  # fmt: skip
TOES = {
    # frame: axes it is controlled on (the left toes stand on the board: x, z only)
    "front_left_toe_link": "xz",
    "rear_left_toe_link": "xz",
    "front_right_toe_link": "xyz",
    "rear_right_toe_link": "xyz",
}
BOARD_COUPLING = {"attach-board": 1.0, "front_left_leg": 1.0, "front_left_foot": 1.0}
LOCKED_SHOULDERS = ["front_left_shoulder", "rear_left_shoulder"]


def set_joints(robot: cq.Robot, q: np.ndarray, values: dict[str, float]) -> np.ndarray:
    """A copy of ``q`` with the named joints set."""
    q = np.array(q, dtype=float)
    for joint, value in values.items():
        q[robot.joint_index(joint)] = value
    return q


def bent_configuration(robot: cq.Robot) -> np.ndarray:
    """Every leg bent (leg 0.5, foot -1.0), the board parallel to the body, world_vert 0.4:
    far from the straight-leg singularity of q = 0."""
    values = {"world_vert": 0.4}
    for leg in cq.Chester.LEGS:
        values[f"{leg}_leg"] = 0.5
        values[f"{leg}_foot"] = -1.0
    values["attach-board"] = 0.5  # = -(front_left_leg + front_left_foot)
    return set_joints(robot, np.zeros(robot.nq), values)


def skate_stack(robot: cq.Robot, q: np.ndarray, offset=(0.02, -0.01, -0.03), speed=(0.1, 0, 0.2)):
    """The skate's stack as the report has it, with toe targets a few cm from where the toes
    are at ``q``: four toes (left x, z; right x, y, z; relative to world_yaw_d, gain 20) in
    level 0, elbow down (every foot toward -π/2, gain 10) in level 1; the shoulders of the
    left legs locked, the world and base prescribed (to their values at ``q`` plus a small
    move), the board coupled. Returns ``(levels, constraints)``."""
    from chester_qp.constraints import Coupling, JointLimits, JointLock, Prescribed
    from chester_qp.tasks import PointTask, PostureTask

    toes = []
    for frame, axes in TOES.items():
        task = PointTask(frame, relative_to="world_yaw_d", axes=axes, gain=20.0)
        p = robot.frame_position(q, frame, "world_yaw_d")
        task.set_target(p + np.asarray(offset), np.asarray(speed, dtype=float))
        toes.append(task)
    elbow = PostureTask({f"{leg}_foot": -np.pi / 2 for leg in cq.Chester.LEGS}, gain=10.0)
    prescribed = Prescribed(WORLD_BASE)
    # A small move of the world and base during the step, as the skate's prescription.
    move = np.array([0.005, 0.0, 0.001, 0.002, -0.001, 0.003, 0.002])
    prescribed.set_values(q[[robot.joint_index(j) for j in WORLD_BASE]] + move)
    constraints = [JointLimits(), JointLock(LOCKED_SHOULDERS), prescribed, Coupling(BOARD_COUPLING)]
    return [toes, [elbow]], constraints


SKATE_DAMPING = [2e-4, 1e-6]

#: The floating quadruped of the floating-base tests (a free trunk, a ball-jointed
#: tail, three hinges a leg), and its feet.
QUADRUPED_MODEL = Path(__file__).parent / "control" / "models" / "floating_quadruped.xml"
QUADRUPED_FEET = ["FR_foot", "FL_foot", "RR_foot", "RL_foot"]


@pytest.fixture(scope="module")
def quadruped() -> cq.Robot:
    """The floating quadruped (:data:`QUADRUPED_MODEL`), one per test module."""
    return cq.Robot(QUADRUPED_MODEL)


def quadruped_stack(robot: cq.Robot):
    """The floating quadruped standing: its four feet held where they are (gain 100/s,
    the whole error corrected each step), its trunk's pose below, the start posture of
    its hinges last. Returns ``(q, feet, goals, trunk, posture, p0, r0)``: the stand
    configuration, the foot tasks and their goals, the trunk's and the posture's tasks,
    and the trunk's pose at ``q``."""
    q = robot.q_keyframe("stand")
    feet = [cq.PointTask(f, gain=100.0, name=f) for f in QUADRUPED_FEET]
    goals = [robot.frame_position(q, f) for f in QUADRUPED_FEET]
    for task, goal in zip(feet, goals):
        task.set_target(goal)
    p0, r0 = robot.frame_pose(q, "trunk")
    trunk = cq.FrameTask("trunk", gain=10.0)
    hinges = {j: float(q[robot.joint_index(j)]) for j in robot.joint_names if "_joint" in j}
    posture = cq.PostureTask(hinges, gain=2.0, cost=1e-2)
    return q, feet, goals, trunk, posture, p0, r0


# -- hypothesis profiles ------------------------------------------------------------------
# "ci" (the default) keeps the fuzzing to a few hundred examples in all; run the larger
# profile by hand with HYPOTHESIS_PROFILE=thorough pytest tests/test_fuzz.py.
import os  # noqa: E402

from hypothesis import HealthCheck, settings  # noqa: E402

# "ci" is derandomized: every run draws the same examples, so a run fails only for a
# change of the code (a counterexample found by "thorough" is kept as a test of its own).
settings.register_profile(
    "ci",
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "thorough", max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# -- finite differences -------------------------------------------------------------------

FD_STEP = 1e-6  # central differences: truncation ~h², round-off ~eps/h, both << 1e-6
JACOBIAN_TOL = 1e-6  # analytic against finite-difference Jacobians


def finite_difference_jacobian(task, configuration, q, h=FD_STEP):
    """Central differences of ``task.compute_error`` in every joint."""
    columns = []
    for i in range(q.size):
        dq = np.zeros(q.size)
        dq[i] = h
        configuration.update(q + dq)
        plus = task.compute_error(configuration)
        configuration.update(q - dq)
        minus = task.compute_error(configuration)
        columns.append((plus - minus) / (2 * h))
    configuration.update(q)
    return np.stack(columns, axis=1)
