"""MuJoCo's forward kinematics as a C function a compiled kernel can call.

A loop over many configurations (a run's record posing its rows) spends more on each
row's Python than on ``mj_kinematics`` itself: setting ``qpos``, the bindings' call
and copying the poses out. A kernel calling MuJoCo's C function itself does the same
work, the same function on the same structs (so the same numbers, bit for bit), with
none of that. :func:`kinematics_function` is that function, from the MuJoCo library
the Python bindings ship, and :func:`address` the address of a model's or a data's C
struct, to hand to it.

Why this reads a private name of the bindings (``_address``): they have no public
way to hand their structs to compiled code, and this is the address they keep for
that purpose (``MjModel`` and ``MjData`` each have one). Where either is missing (a
MuJoCo build without its library beside the bindings, or bindings without
``_address``), :func:`kinematics_function` gives None and callers keep their Python
loops.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import mujoco

__all__ = ["address", "kinematics_function"]


@functools.lru_cache(maxsize=1)
def kinematics_function() -> Any | None:
    """``mj_kinematics(model, data)`` of the MuJoCo library the bindings load, as a
    ctypes function of two addresses (:func:`address`), or None where the library or
    the structs' addresses cannot be had.

    A compiled kernel takes it as an argument and calls it on a model and a data
    whose arrays it reads and writes through the bindings' views (``qpos``, ``xpos``,
    …: the data's own memory). The call runs without the GIL, as the bindings' does.
    """
    if not hasattr(mujoco.MjData, "_address") or not hasattr(mujoco.MjModel, "_address"):
        return None
    folder = Path(mujoco.__file__).parent
    # The file the bindings link: loading it again gives the library already loaded.
    libraries = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not libraries:
        return None
    try:
        function = ctypes.CDLL(str(libraries[0])).mj_kinematics
    except (OSError, AttributeError):
        return None
    # Addresses as unsigned integers: what address gives, and a pointer's ABI.
    function.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
    function.restype = None
    return function


def address(struct: mujoco.MjModel | mujoco.MjData) -> int:
    """The address of a model's or a data's C struct, for :func:`kinematics_function`
    (valid while ``struct`` lives)."""
    return int(struct._address)
