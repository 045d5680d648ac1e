"""MuJoCo's forward kinematics and distance query as C functions a compiled kernel
can call.

A loop over many configurations (a run's record posing its rows) spends more on each
row's Python than on ``mj_kinematics`` itself: setting ``qpos``, the bindings' call
and copying the poses out. A kernel calling MuJoCo's C function itself does the same
work, the same function on the same structs (so the same numbers, bit for bit), with
none of that. :func:`kinematics_function` is that function, from the MuJoCo library
the Python bindings ship, :func:`distance_function` ``mj_geomDistance`` (a run's
clearance measures hundreds of rows of a few pairs each), and :func:`address` the
address of a model's or a data's C struct, to hand to them.

A step's own calls (its forward kinematics, its integration on the manifold) go
through :func:`function_address` and the two calls a kernel makes with it,
:func:`call_model_data` and :func:`call_integrate`: the function's address is a plain
integer argument, which a kernel takes at the cost of a number (a ctypes function
argument costs a few µs a call, more than those functions' own work on a robot).

Why this reads a private name of the bindings (``_address``): they have no public
way to hand their structs to compiled code, and this is the address they keep for
that purpose (``MjModel`` and ``MjData`` each have one). Where either is missing (a
MuJoCo build without its library beside the bindings, or bindings without
``_address``), the functions are None and callers keep their Python loops.
"""

from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path
from typing import Any

import mujoco
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

__all__ = [
    "ANALYTIC_SHAPES",
    "address",
    "call_integrate",
    "call_model_data",
    "distance_function",
    "function_address",
    "kinematics_function",
]

#: The shapes whose pairs' distances MuJoCo finds by its analytic colliders, which take
#: no memory of the data's stack: a query of two of them cannot end in MuJoCo's error
#: (its stack run out) inside a compiled loop, where no Python handler is in place
#: (the bindings turn that error into an exception around their own calls only). A
#: caller queries other pairs through the bindings.
ANALYTIC_SHAPES = frozenset(
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_BOX,
    )
)


def _library() -> ctypes.CDLL | None:
    """The MuJoCo library the bindings have loaded, or None where it or the structs'
    addresses cannot be had.

    Only a library already in the process is taken (``RTLD_NOLOAD``: another copy
    beside the bindings is never loaded), and only if it reports the bindings' own
    version: a library of another version would read the bindings' structs with
    another layout."""
    if not hasattr(mujoco.MjData, "_address") or not hasattr(mujoco.MjModel, "_address"):
        return None
    version = mujoco.mj_versionString()
    folder = Path(mujoco.__file__).parent
    # The library file of this version (Linux, then macOS); others: none.
    candidates = [folder / f"libmujoco.so.{version}", folder / f"libmujoco.{version}.dylib"]
    no_load = getattr(os, "RTLD_NOLOAD", None)
    if no_load is None:
        return None
    for path in candidates:
        if not path.is_file():
            continue
        try:
            library = ctypes.CDLL(str(path), mode=no_load | ctypes.RTLD_GLOBAL)
        except OSError:  # not the library the bindings loaded
            continue
        library.mj_versionString.restype = ctypes.c_char_p
        if library.mj_versionString().decode() == version:
            return library
    return None


@functools.lru_cache(maxsize=1)
def distance_function() -> Any | None:
    """``mj_geomDistance(model, data, geom1, geom2, distmax, fromto)`` of the MuJoCo
    library the bindings load, as a ctypes function (the model and the data by
    :func:`address`, ``fromto`` an address too: 0 for none), or None where it cannot
    be had. It reads the shapes' poses from the data (``geom_xpos``, ``geom_xmat``)."""
    library = _library()
    function = None if library is None else getattr(library, "mj_geomDistance", None)
    if function is None:
        return None
    function.argtypes = [
        ctypes.c_size_t, ctypes.c_size_t, ctypes.c_int, ctypes.c_int, ctypes.c_double,
        ctypes.c_size_t,
    ]  # fmt: skip
    function.restype = ctypes.c_double
    return function


@functools.lru_cache(maxsize=1)
def kinematics_function() -> Any | None:
    """``mj_kinematics(model, data)`` of the MuJoCo library the bindings load, as a
    ctypes function of two addresses (:func:`address`), or None where the library or
    the structs' addresses cannot be had.

    A compiled kernel takes it as an argument and calls it on a model and a data
    whose arrays it reads and writes through the bindings' views (``qpos``, ``xpos``,
    …: the data's own memory). The call runs without the GIL, as the bindings' does.
    """
    library = _library()
    function = None if library is None else getattr(library, "mj_kinematics", None)
    if function is None:
        return None
    # Addresses as unsigned integers: what address gives, and a pointer's ABI.
    function.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
    function.restype = None
    return function


def address(struct: mujoco.MjModel | mujoco.MjData) -> int:
    """The address of a model's or a data's C struct, for :func:`kinematics_function`
    and :func:`distance_function` (valid while ``struct`` lives)."""
    return int(struct._address)


@functools.cache
def function_address(name: str) -> int:
    """The address of the C function ``name`` (``"mj_kinematics"``,
    ``"mj_integratePos"``) of the MuJoCo library the bindings load, for
    :func:`call_model_data` or :func:`call_integrate` in a kernel; 0 where it cannot be
    had (then callers use the bindings)."""
    library = _library()
    function = None if library is None else getattr(library, name, None)
    if function is None:
        return 0
    return int(ctypes.cast(function, ctypes.c_void_p).value or 0)


def _pointer(builder: ir.IRBuilder, value: ir.Value, to: ir.Type) -> ir.Value:
    return builder.inttoptr(value, to.as_pointer())


@intrinsic
def call_model_data(typingctx: Any, function: Any, model: Any, data: Any) -> Any:
    """``function(model, data)`` inside a kernel: a ``void f(const mjModel*, mjData*)``
    of MuJoCo (``mj_kinematics``) by its :func:`function_address`, on the structs'
    :func:`address` (three integers)."""
    if not all(isinstance(t, types.Integer) for t in (function, model, data)):
        return None

    def codegen(context: Any, builder: ir.IRBuilder, signature: Any, args: Any) -> Any:
        byte = ir.IntType(8)
        kind = ir.FunctionType(ir.VoidType(), [byte.as_pointer(), byte.as_pointer()])
        call = _pointer(builder, args[0], kind)
        builder.call(call, [_pointer(builder, args[1], byte), _pointer(builder, args[2], byte)])
        return context.get_dummy_value()

    return types.void(function, model, data), codegen


@intrinsic
def call_integrate(typingctx: Any, function: Any, model: Any, qpos: Any, qvel: Any, dt: Any) -> Any:
    """``function(model, qpos, qvel, dt)`` inside a kernel: MuJoCo's
    ``mj_integratePos`` by its :func:`function_address`, on the model's
    :func:`address` and two float64 arrays' data addresses (``a.ctypes.data``), in
    place on ``qpos``."""
    if not all(isinstance(t, types.Integer) for t in (function, model, qpos, qvel)):
        return None
    if not isinstance(dt, types.Float):
        return None

    def codegen(context: Any, builder: ir.IRBuilder, signature: Any, args: Any) -> Any:
        byte, real = ir.IntType(8), ir.DoubleType()
        kind = ir.FunctionType(
            ir.VoidType(), [byte.as_pointer(), real.as_pointer(), real.as_pointer(), real]
        )
        call = _pointer(builder, args[0], kind)
        pointers = [
            _pointer(builder, args[1], byte),
            _pointer(builder, args[2], real),
            _pointer(builder, args[3], real),
        ]
        builder.call(call, [*pointers, args[4]])  # dt, a float64 by the signature
        return context.get_dummy_value()

    return types.void(function, model, qpos, qvel, types.float64), codegen
