"""The joint motions a scenario prescribes, from its ``[prescribed.JOINT]`` tables.

Each table's ``kind`` names a motion of :mod:`.trajectories`; :data:`JOINT_MOTIONS`
maps every kind to the function that reads its table, and is the one list of the
kinds a file may give. Angles may be given in degrees (``amplitude_deg``,
``value_deg``, ``offset_deg``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from ...model.robot import Robot
from .tables import Table
from .trajectories import Constant, JointMotion, Ramp, Sine, SineSquared

__all__ = ["JOINT_MOTIONS", "read_motion", "read_prescribed"]


def _constant(table: Table) -> JointMotion:
    table.allow("kind", "value", "value_deg")
    return Constant(table.angle("value"))


def _sine(table: Table) -> JointMotion:
    table.allow("kind", "amplitude", "amplitude_deg", "omega", "phase", "offset", "offset_deg")
    return Sine(
        table.angle("amplitude"),
        table.number("omega"),
        table.number("phase", 0.0),
        table.angle("offset", 0.0),
    )


def _sine_squared(table: Table) -> JointMotion:
    table.allow("kind", "amplitude", "amplitude_deg", "omega", "offset", "offset_deg")
    return SineSquared(table.angle("amplitude"), table.number("omega"), table.angle("offset", 0.0))


def _ramp(table: Table) -> JointMotion:
    table.allow("kind", "start", "rate", "min", "max")
    low = table.number("min") if table.has("min") else -np.inf
    high = table.number("max") if table.has("max") else np.inf
    if not low <= high:
        raise table.error("min", f"must not exceed max ({high:g}), got {low:g}")
    return Ramp(table.number("start"), table.number("rate"), low, high)


#: The ``kind`` of a ``[prescribed.JOINT]`` table → the function that reads it.
JOINT_MOTIONS: Mapping[str, Callable[[Table], JointMotion]] = {
    "constant": _constant,
    "sin": _sine,
    "sin2": _sine_squared,
    "ramp": _ramp,
}


def read_motion(table: Table) -> JointMotion:
    """The joint motion one ``[prescribed.JOINT]`` table describes."""
    kind = table.choice("kind", list(JOINT_MOTIONS))
    return JOINT_MOTIONS[kind](table)


def read_prescribed(table: Table, robot: Robot) -> dict[str, JointMotion]:
    """The ``[prescribed]`` table: ``{joint: motion}``, in the file's order."""
    motions = {}
    for joint in table.data:
        table.resolve(joint, robot.joint_index, joint)
        motions[joint] = read_motion(table.table(joint))
    return motions
