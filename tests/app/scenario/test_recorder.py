"""The recorder's batches give the numbers a step-by-step record gives, bit for bit."""

import mink
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.app.scenario import recorder


@pytest.fixture(scope="module")
def skate():
    return cq.load_scenario("skate")


@pytest.mark.parametrize("mode", ["hqp", "dls"])
def test_batches_of_any_size_record_the_same_run(skate, mode, monkeypatch):
    whole = skate.run(duration=1.0, mode=mode, clearance=False)
    monkeypatch.setattr(recorder, "BATCH", 7)  # 100 steps: 14 batches and a part
    batched = skate.run(duration=1.0, mode=mode, clearance=False)
    for table in ("task_error", "condition"):
        for name, values in getattr(whole, table).items():
            np.testing.assert_array_equal(getattr(batched, table)[name], values, err_msg=name)
    for name in ("q", "qdot", "limit_excess", "coupling_error"):
        np.testing.assert_array_equal(getattr(batched, name), getattr(whole, name))


# hqp: a step's poses come from the controller's next kinematics; dls evaluates after
# moving the prescribed joints, so the recorder runs the kinematics itself.
@pytest.mark.parametrize("mode", ["hqp", "dls"])
def test_batched_errors_and_rates_are_those_of_each_step_measured_alone(skate, mode):
    rollout = skate.run(duration=0.6, mode=mode, clearance=False)
    configuration = mink.Configuration(skate.robot.mj_model)
    robot = skate.robot
    q_previous = skate.q_start
    for i, t in enumerate(rollout.t):
        configuration.update(rollout.q[i])
        for spec in skate.task_specs:
            alone = float(np.linalg.norm(spec.error(configuration, t)))
            assert rollout.task_error[spec.name][i] == alone, (spec.name, i)  # exactly
        np.testing.assert_array_equal(rollout.qdot[i], (rollout.q[i] - q_previous) / skate.dt)
        excess = max(np.max(robot.lower - rollout.q[i]), np.max(rollout.q[i] - robot.upper), 0.0)
        assert rollout.limit_excess[i] == excess
        q_previous = rollout.q[i]


def test_condition_numbers_are_those_each_step_reports(skate):
    scenario = skate.copy()
    controller, prescribed = scenario.build_controller(mode="dls")
    rollout = skate.run(duration=0.3, mode="dls", clearance=False)
    q = skate.q_start.copy()
    for k in range(rollout.steps):
        prescribed.set_values(scenario.prescribed_values((k + 1) * skate.dt, q))
        scenario.set_targets(k * skate.dt, (k + 1) * skate.dt)
        q, info = controller.step(q, skate.dt)
        for name, value in info.condition.items():
            assert rollout.condition[name][k] == value, (name, k)


@pytest.mark.parametrize(("mode", "own"), [("hqp", 1), ("dls", 30)])
def test_the_recorder_runs_the_kinematics_only_where_the_controller_has_not(
    skate, mode, own, monkeypatch
):
    from chester_qp.app.scenario import scenario as scenario_module

    made, calls = [], []

    class Watched(recorder.Recorder):
        def __init__(self, *args):
            super().__init__(*args)
            made.append(self)

    kinematics = recorder.mujoco.mj_kinematics

    def counted(model, data):
        calls.append(data)
        kinematics(model, data)

    monkeypatch.setattr(scenario_module, "Recorder", Watched)
    monkeypatch.setattr(recorder.mujoco, "mj_kinematics", counted)
    rollout = skate.run(duration=0.3, mode=mode, clearance=False)
    (made,) = made
    # hqp: only the last step's (no step follows it); dls: every step's, as its
    # controller evaluates after moving the prescribed joints.
    assert rollout.steps == 30
    assert sum(1 for data in calls if data is made.data) == own
    assert made.waiting == -1  # every row's poses were taken
