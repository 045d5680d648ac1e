"""Fuzzing the controller: random stacks of point and posture tasks over random levels,
random targets (reachable or not), configurations and gains, in every mode. Whatever
the stack, a step returns a finite configuration that keeps every hard constraint.

The default profile runs a few hundred examples in all; HYPOTHESIS_PROFILE=thorough
runs thousands (see conftest.py).
"""

import numpy as np
import pytest
from conftest import BOARD_COUPLING, LOCKED_SHOULDERS, WORLD_BASE
from hypothesis import assume, given
from hypothesis import strategies as st

import chester_qp as cq

LIMIT_TOL = 1e-9  # joint limits, QP modes
EXACT_TOL = 1e-12  # locks and prescriptions are set, not solved
COUPLING_TOL = 1e-9

FRAMES = [
    "front_left_toe_link", "rear_left_toe_link", "front_right_toe_link", "rear_right_toe_link",
    "front_left_foot_link", "rear_right_leg_link", "board", "base_link",
]  # fmt: skip
REFERENCES = [None, "world_yaw_d", "base_link", "front_right_shoulder_link"]
AXES = ["x", "y", "z", "xy", "xz", "yz", "xyz"]
LEG_JOINTS = [f"{leg}_{part}" for leg in cq.Chester.LEGS for part in ("shoulder", "leg", "foot")]


def configuration(robot, draw):
    unit = np.array(draw(st.lists(st.floats(0, 1), min_size=20, max_size=20)))
    lower, upper = np.maximum(robot.lower, -3.0), np.minimum(robot.upper, 3.0)
    return lower + unit * (upper - lower)


@st.composite
def stacks(draw, robot):
    """A random stack, its constraints, a start configuration and a mode."""
    q = configuration(robot, draw)
    levels = []
    names = iter(range(100))
    for _ in range(draw(st.integers(1, 3))):
        level = []
        for _ in range(draw(st.integers(1, 3))):
            gain = draw(st.floats(0.0, 100.0))
            if draw(st.booleans()):
                frame = draw(st.sampled_from(FRAMES))
                reference = draw(st.sampled_from(REFERENCES))
                assume(frame != reference)
                task = cq.PointTask(
                    frame, reference, axes=draw(st.sampled_from(AXES)), gain=gain,
                    name=f"point_{next(names)}",
                )  # fmt: skip
                offset = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3)))
                velocity = np.array(draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
                task.set_target(robot.frame_position(q, frame, reference) + offset, velocity)
            else:
                joints = draw(
                    st.lists(st.sampled_from(LEG_JOINTS), min_size=1, max_size=4, unique=True)
                )
                targets = {j: draw(st.floats(-3.0, 3.0)) for j in joints}
                task = cq.PostureTask(targets, gain=gain, name=f"posture_{next(names)}")
            level.append(task)
        levels.append(level)
    prescribed = cq.Prescribed(WORLD_BASE)
    idx = [robot.joint_index(j) for j in WORLD_BASE]
    unit = np.array(draw(st.lists(st.floats(0, 1), min_size=7, max_size=7)))
    lower, upper = np.maximum(robot.lower[idx], -3.0), np.minimum(robot.upper[idx], 3.0)
    prescribed.set_values(lower + unit * (upper - lower))
    constraints = [
        cq.JointLimits(),
        cq.JointLock(LOCKED_SHOULDERS),
        prescribed,
        cq.Coupling(BOARD_COUPLING, name="board"),
    ]
    damping = draw(st.sampled_from([1e-6, 1e-4, "per level"]))
    if damping == "per level":
        damping = [2e-4] + [1e-6] * (len(levels) - 1)
    return q, levels, constraints, damping


@st.composite
def report_stacks(draw, robot):
    """A stack the report's controller takes: toes in level 0, postures in level 1."""
    q = configuration(robot, draw)
    toes = draw(st.lists(st.sampled_from(cq.Chester.LEGS), min_size=1, max_size=4, unique=True))
    level0 = []
    for leg in toes:
        task = cq.PointTask(
            f"{leg}_toe_link", "world_yaw_d", axes="xz" if leg.endswith("left") else "xyz",
            gain=draw(st.floats(0.0, 100.0)),
        )  # fmt: skip
        offset = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3)))
        task.set_target(robot.frame_position(q, task.frame, "world_yaw_d") + offset)
        level0.append(task)
    # The report's posture acts in the toes' null spaces: on the feet of those legs.
    posture = cq.PostureTask(
        {f"{leg}_foot": -np.pi / 2 for leg in toes}, gain=draw(st.floats(0.0, 50.0))
    )
    prescribed = cq.Prescribed(WORLD_BASE)
    prescribed.set_values(q[[robot.joint_index(j) for j in WORLD_BASE]])
    constraints = [
        cq.JointLock(LOCKED_SHOULDERS),
        prescribed,
        cq.Coupling(BOARD_COUPLING, name="board"),
    ]
    gamma = draw(st.sampled_from([0.0, 0.01, 0.1, 1.0]))
    return q, [level0, [posture]], constraints, gamma


def check_hard_constraints(robot, controller, prescribed, q, q_next, limits=True):
    assert np.all(np.isfinite(q_next))
    locked = [robot.joint_index(j) for j in LOCKED_SHOULDERS]
    assert np.max(np.abs(q_next[locked] - q[locked])) <= EXACT_TOL
    idx = [robot.joint_index(j) for j in WORLD_BASE]
    assert np.max(np.abs(q_next[idx] - prescribed.values)) <= EXACT_TOL
    assert np.max(np.abs(controller.coupling_errors(q_next))) <= COUPLING_TOL
    if limits:
        assert np.all(q_next >= robot.lower - LIMIT_TOL)
        assert np.all(q_next <= robot.upper + LIMIT_TOL)


@pytest.mark.filterwarnings("ignore:task .* are locked or prescribed")
@pytest.mark.parametrize("mode", ["hqp", "weighted"])
def test_random_stacks_keep_every_hard_constraint(robot, mode):
    @given(case=stacks(robot))
    def run(case):
        q, levels, constraints, damping = case
        try:
            controller = cq.Controller(robot, levels, constraints, mode=mode, damping=damping)
        except cq.TaskDefinitionError:
            assume(False)  # a task that no free joint moves is refused, by design
        prescribed = constraints[2]
        for _ in range(3):
            q_next, info = controller.step(q, 0.01)
            check_hard_constraints(robot, controller, prescribed, q, q_next)
            assert np.all(np.isfinite(info.level_residuals))
            q = q_next

    run()


def test_random_report_stacks_stay_finite_and_exact(robot):
    @given(case=report_stacks(robot))
    def run(case):
        q, levels, constraints, gamma = case
        controller = cq.Controller(robot, levels, constraints, mode="dls", dls_damping=gamma)
        prescribed = constraints[1]
        for _ in range(3):
            try:
                q_next, _ = controller.step(q, 0.01)
            except cq.InvalidInputError as error:
                # γ = 0 at an exactly singular Jacobian has no finite answer: refused.
                assert gamma == 0.0 and "non-finite" in str(error)
                return
            check_hard_constraints(robot, controller, prescribed, q, q_next, limits=False)
            q = q_next

    run()


# ---- files and numbers from outside ------------------------------------------------


@pytest.fixture(scope="module")
def saved_log(tmp_path_factory):
    rollout = cq.load_scenario("skate").run(duration=0.2)
    path = rollout.save(tmp_path_factory.mktemp("fuzz") / "log.npz")
    return rollout, path.read_bytes()


def test_damaged_logs_are_refused_or_read_whole(saved_log, tmp_path):
    """Any bytes changed, cut off or added: Rollout.load refuses the file with an
    InvalidInputError naming it, or reads the very log that was saved."""
    rollout, raw = saved_log
    path = tmp_path / "damaged.npz"

    @given(
        edits=st.lists(
            st.tuples(st.integers(0, len(raw) - 1), st.integers(0, 255)), min_size=1, max_size=4
        ),
        cut=st.one_of(st.none(), st.integers(0, len(raw))),
        tail=st.binary(max_size=8),
    )
    def run(edits, cut, tail):
        damaged = bytearray(raw)
        for position, value in edits:
            damaged[position] = value
        damaged = bytes(damaged[:cut] if cut is not None else damaged) + tail
        path.write_bytes(damaged)
        try:
            again = cq.Rollout.load(path)
        except cq.InvalidInputError as error:
            assert "damaged.npz" in str(error)
            return
        np.testing.assert_array_equal(again.q, rollout.q)
        np.testing.assert_array_equal(again.t, rollout.t)
        assert again.summary() == {**rollout.summary(), "timing": again.summary()["timing"]}

    run()


def test_numbers_are_floats_or_an_invalid_input():
    """as_number takes numbers, and refuses everything else (bools and text included)
    with an InvalidInputError: never another exception, never a bool or text as 1."""
    from chester_qp.errors import as_number

    values = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**400), 10**400),
        st.booleans(),
        st.text(max_size=5),
        st.binary(max_size=3),
        st.none(),
        st.lists(st.one_of(st.floats(), st.booleans(), st.text(max_size=2)), max_size=3),
        st.complex_numbers(),
    )

    @given(value=values)
    def run(value):
        try:
            number = as_number(value, "x")
        except cq.InvalidInputError:
            return
        assert type(number) is float and np.isfinite(number)
        assert not isinstance(value, (bool, str, bytes))
        assert not (isinstance(value, list) and any(isinstance(v, (bool, str)) for v in value))

    run()
