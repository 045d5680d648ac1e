"""MuJoCo's C kinematics, for compiled kernels: the function the bindings call."""

import ctypes
import sys
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from chester_qp.model import native
from chester_qp.model.dofs import Dofs
from chester_qp.model.native import address, distance_function, kinematics_function


def native_or_skip(function):
    """The native function; on Linux, whose MuJoCo wheel ships its library beside the
    bindings, it must be there; elsewhere its absence is the documented fallback."""
    if function is None and sys.platform != "linux":
        pytest.skip("no MuJoCo library file of the bindings' version here (the Python loops run)")
    assert function is not None
    return function


def test_the_c_function_computes_what_the_bindings_call_computes(robot, rng):
    function = native_or_skip(kinematics_function())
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


def answers_with(monkeypatch, target, name, value):
    """The two functions' answers with ``target.name`` set to ``value`` (the answers
    they keep cleared before, and after ``value`` is undone)."""
    for function in (kinematics_function, distance_function):
        function.cache_clear()
    monkeypatch.setattr(target, name, value)
    try:
        return kinematics_function(), distance_function()
    finally:
        monkeypatch.undo()
        for function in (kinematics_function, distance_function):
            function.cache_clear()


def test_without_the_bindings_addresses_there_is_no_function(monkeypatch):
    bare = SimpleNamespace(MjData=object, MjModel=object, __file__=mujoco.__file__)
    assert answers_with(monkeypatch, native, "mujoco", bare) == (None, None)
    assert kinematics_function() is not None
    assert distance_function() is not None


def test_the_c_distance_is_what_the_bindings_distance_is(robot, rng):
    function = native_or_skip(distance_function())
    model = robot.mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = rng.uniform(-0.5, 0.5, model.nq)
    mujoco.mj_kinematics(model, data)
    for a, b in [(0, 5), (3, 40), (10, 20)]:
        ours = function(address(model), address(data), a, b, 1.0, 0)
        assert ours == mujoco.mj_geomDistance(model, data, a, b, 1.0, None)  # exact


def test_a_library_of_another_version_is_not_taken(monkeypatch):
    # The bindings' version names the file: one of another version is never loaded.
    assert answers_with(monkeypatch, native.mujoco, "mj_versionString", lambda: "0.0.0") == (
        None,
        None,
    )


def test_a_functions_address_is_the_librarys_function():
    address_of = native.function_address("mj_integratePos")
    if not address_of and sys.platform != "linux":
        pytest.skip("no MuJoCo library file of the bindings' version here (the bindings run)")
    library = native._library()
    expected = ctypes.cast(library.mj_integratePos, ctypes.c_void_p).value
    assert address_of == expected
    assert native.function_address("mj_no_such_function") == 0


def test_the_compiled_integration_is_mujocos(quadruped, rng):
    # Dofs.integrate from compiled code against the bindings' mj_integratePos, byte for
    # byte, over a free joint, a ball joint and hinges; the quaternions stay unit.
    dofs = Dofs(quadruped)
    if dofs.native_integration is None:
        native_or_skip(None)
    model = quadruped.mj_model
    q = quadruped.q_keyframe("stand")
    for _ in range(20):
        dq = rng.normal(size=quadruped.nv)
        ours = dofs.integrate(q, dq)
        theirs = q.copy()
        mujoco.mj_integratePos(model, theirs, dq, 1.0)
        assert ours.tobytes() == theirs.tobytes()
        q = ours
    # A view that is not contiguous goes to the bindings, with the same numbers.
    wide = np.zeros((quadruped.nv, 2))
    wide[:, 0] = rng.normal(size=quadruped.nv)
    theirs = q.copy()
    mujoco.mj_integratePos(model, theirs, np.ascontiguousarray(wide[:, 0]), 1.0)
    assert dofs.integrate(q, wide[:, 0]).tobytes() == theirs.tobytes()
