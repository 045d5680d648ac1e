"""A thread's released configuration serves its next controller of the same model,
set back to where a new one starts. (Every test loads its own model, so a spare left
by an earlier test is of another model and never taken here.)"""

import threading

import mink
import mujoco
import numpy as np
import pytest

import chester_qp as cq
from chester_qp.control.configurations import configuration_for, release

MOCAP = """
<mujoco>
  <worldbody>
    <body name="target" mocap="true" pos="0.1 0.2 0.3"/>
    <body name="arm"><joint name="j" type="hinge"/><geom size="0.1"/></body>
  </worldbody>
</mujoco>
"""


def test_a_released_configuration_is_the_next_one_of_its_model_as_a_new_one_starts(robot, rng):
    model = robot.mj_model
    used = configuration_for(model)
    used.update(rng.uniform(-1.0, 1.0, model.nq))  # left elsewhere by its last controller
    release(used)
    again = configuration_for(model)
    assert again is used
    new = mink.Configuration(model)
    for name in ("qpos", "xpos", "xmat", "geom_xpos", "subtree_com", "cdof"):
        assert getattr(again.data, name).tobytes() == getattr(new.data, name).tobytes(), name
    assert configuration_for(model) is not used  # given once, until released again


def test_another_model_or_another_thread_gets_a_new_one(robot):
    model = robot.mj_model
    release(configuration_for(model))
    elsewhere = []
    thread = threading.Thread(target=lambda: elsewhere.append(configuration_for(model)))
    thread.start()
    thread.join()
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    spare = configuration_for(model)
    release(spare)
    assert elsewhere[0] is not spare
    assert configuration_for(other).model is other
    assert configuration_for(model) is spare  # still there for its own model


def test_a_controller_on_a_released_configuration_steps_as_a_new_one(robot):
    skate = cq.load_scenario("skate")
    runs = []
    for _ in range(2):
        own = skate.copy()
        controller, prescribed = own.build_controller(mode="hqp")
        runs.append(controller.configuration)
        q = skate.q_start.copy()
        for k in range(5):
            prescribed.set_values(own.prescribed_values((k + 1) * skate.dt, q))
            own.set_targets(k * skate.dt, (k + 1) * skate.dt)
            q, _ = controller.step(q, skate.dt)
        controller.release()
        runs.append(q)
    assert runs[2] is runs[0]  # the second controller took the first's
    assert np.asarray(runs[1]).tobytes() == np.asarray(runs[3]).tobytes()


def test_a_released_controller_steps_no_more(robot):
    # Its data may serve another controller by then: a step is refused by name, and a
    # second release hands nothing on again.
    skate = cq.load_scenario("skate")
    controller, _ = skate.copy().build_controller(mode="dls")
    controller.release()
    controller.release()
    taken = configuration_for(skate.robot.mj_model)
    assert taken is controller.configuration
    assert configuration_for(skate.robot.mj_model) is not taken  # released once only
    with pytest.raises(cq.ConcurrentUseError, match="release"):
        controller.step(skate.q_start, skate.dt)


def test_a_released_data_is_reset_as_a_new_one_starts():
    # Everything a controller's steps or a user's tasks may leave in the data (mocap
    # poses, velocities, time) is back at the model's defaults, as in a new one.
    model = mujoco.MjModel.from_xml_string(MOCAP)
    used = configuration_for(model)
    used.data.mocap_pos[:] = 5.0
    used.data.qvel[:] = 1.0
    used.data.time = 3.0
    release(used)
    again = configuration_for(model)
    new = mink.Configuration(model)
    for name in ("mocap_pos", "mocap_quat", "qvel", "qpos", "xpos"):
        assert getattr(again.data, name).tobytes() == getattr(new.data, name).tobytes(), name
    assert again.data.time == 0.0


def test_a_controller_is_not_released_while_it_steps(robot):
    # A step under way in another thread holds the controller: release is refused,
    # and the data stays the controller's.
    skate = cq.load_scenario("skate")
    controller, _ = skate.copy().build_controller(mode="dls")
    controller._stepping.acquire()  # as a step running in another thread holds it
    try:
        with pytest.raises(cq.ConcurrentUseError, match="release"):
            controller.release()
    finally:
        controller._stepping.release()
    assert configuration_for(skate.robot.mj_model) is not controller.configuration
