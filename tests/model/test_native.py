"""MuJoCo's C kinematics, for compiled kernels: the function the bindings call."""

import ctypes
from types import SimpleNamespace

import mujoco

from chester_qp.model import native
from chester_qp.model.native import address, kinematics_function


def test_the_c_function_computes_what_the_bindings_call_computes(robot, rng):
    function = kinematics_function()
    assert function is not None  # the wheel ships its library beside the bindings
    model = robot.mj_model
    ours, theirs = mujoco.MjData(model), mujoco.MjData(model)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, model.nq)
        ours.qpos[:] = theirs.qpos[:] = q
        function(address(model), address(ours))
        mujoco.mj_kinematics(model, theirs)
        for name in ("xpos", "xmat", "xquat", "geom_xpos", "geom_xmat"):
            assert getattr(ours, name).tobytes() == getattr(theirs, name).tobytes(), name


def test_an_address_is_that_of_the_struct_itself(robot):
    data = mujoco.MjData(robot.mj_model)
    # mjData's first field is its arena's size in bytes (narena, a size_t).
    assert ctypes.c_size_t.from_address(address(data)).value == data.narena
    assert address(data) != address(mujoco.MjData(robot.mj_model))


def test_without_the_bindings_addresses_there_is_no_function(monkeypatch):
    bare = SimpleNamespace(MjData=object, MjModel=object, __file__=mujoco.__file__)
    kinematics_function.cache_clear()
    monkeypatch.setattr(native, "mujoco", bare)
    try:
        assert kinematics_function() is None
    finally:
        monkeypatch.undo()
        kinematics_function.cache_clear()
    assert kinematics_function() is not None
