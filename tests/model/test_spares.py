"""A thread's spare of a model: taken once by the next user of that model only."""

import threading

import mujoco

from chester_qp.model.spares import ThreadSpare

ONE = "<mujoco><worldbody><body><joint/><geom size='0.1'/></body></worldbody></mujoco>"


def test_a_spare_is_taken_once_by_its_own_model_in_its_own_thread():
    spare: ThreadSpare[str] = ThreadSpare()
    model, other = mujoco.MjModel.from_xml_string(ONE), mujoco.MjModel.from_xml_string(ONE)
    assert spare.take(model) is None  # nothing left yet
    spare.leave(model, "data")
    assert spare.take(other) is None  # another model's (it stays)
    elsewhere = []
    thread = threading.Thread(target=lambda: elsewhere.append(spare.take(model)))
    thread.start()
    thread.join()
    assert elsewhere == [None]  # another thread's spare is its own
    assert spare.take(model) == "data"
    assert spare.take(model) is None  # given once, until left again
