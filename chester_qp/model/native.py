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

Why this reads a private name of the bindings (``_address``): they have no public
way to hand their structs to compiled code, and this is the address they keep for
that purpose (``MjModel`` and ``MjData`` each have one). Where either is missing (a
MuJoCo build without its library beside the bindings, or bindings without
``_address``), the functions are None and callers keep their Python loops.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import mujoco

__all__ = ["address", "distance_function", "kinematics_function"]


def _library() -> ctypes.CDLL | None:
    """The MuJoCo library the bindings load, or None where it or the structs'
    addresses cannot be had (asked once by each function, which keeps its answer)."""
    if not hasattr(mujoco.MjData, "_address") or not hasattr(mujoco.MjModel, "_address"):
        return None
    folder = Path(mujoco.__file__).parent
    # The file the bindings link: loading it again gives the library already loaded.
    libraries = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not libraries:
        return None
    try:
        return ctypes.CDLL(str(libraries[0]))
    except OSError:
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
