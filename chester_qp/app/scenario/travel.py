r"""A scenario's travel (``[travel]``): the body moves along its heading at a set speed.

Each step the three translation joints move ``speed·Δt`` along
:math:`d = R_z(\text{yaw})\,R_y(\text{pitch})\,[1, 0, 0]`, the yaw and pitch being
the values of two joints at the end of the step; ``wrap`` makes one translation joint
jump back once it reaches a value, so that a long run stays on a finite slope.

.. code-block:: toml

    [travel]
    speed = 0.5
    x = "world_horiz"
    y = "world_y"
    z = "world_vert"
    yaw = "world_yaw"
    pitch = "base_roll"
    wrap = { joint = "world_horiz", at = 3.0, to = -3.0 }
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ...model.robot import Robot
from .tables import Table
from .trajectories import JointMotion

__all__ = ["Travel", "read_travel"]


@dataclass(frozen=True)
class Travel:
    """The travel of a scenario.

    Attributes
    ----------
    speed
        Along the heading, in m/s.
    joints
        Indices in ``q`` of the x, y and z translation joints.
    yaw, pitch
        Indices of the joints whose values turn the heading.
    wrap
        ``(joint index, at, to)``: the joint jumps to ``to`` once it reaches ``at``;
        or None.
    """

    speed: float
    joints: tuple[int, int, int]
    yaw: int
    pitch: int
    wrap: tuple[int, float, float] | None

    def move(
        self, values: dict[str, float], q_previous: np.ndarray, dt: float, names: Sequence[str]
    ) -> None:
        """Add the translation joints' values at the end of a step to ``values``.

        Parameters
        ----------
        values
            The prescribed joints' values at the end of the step so far, by name; the
            yaw and pitch are taken from there when prescribed, else from
            ``q_previous``.
        q_previous
            The configuration at the start of the step.
        dt
            The step (s).
        names
            The robot's joint names, in the order of ``q``.
        """
        yaw = values.get(names[self.yaw], q_previous[self.yaw])
        pitch = values.get(names[self.pitch], q_previous[self.pitch])
        for j, value in zip(self.joints, self.translation(yaw, pitch, q_previous, dt)):
            values[names[j]] = value

    @staticmethod
    def directions(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
        """``(len(yaw), 3)`` headings ``d`` for arrays of yaw and pitch values: the
        numbers :meth:`translation` computes for each pair."""
        return np.stack(
            [np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)], axis=1
        )

    def translation(
        self, yaw: float, pitch: float, q_previous: np.ndarray, dt: float
    ) -> list[float]:
        """The x, y and z joints' values at the end of a step whose heading is turned
        by ``yaw`` and ``pitch`` (the yaw and pitch joints' values then), from
        ``q_previous``, the configuration at its start."""
        # d = Rz(yaw) Ry(pitch) [1, 0, 0]
        direction = (
            np.cos(yaw) * np.cos(pitch),
            np.sin(yaw) * np.cos(pitch),
            -np.sin(pitch),
        )
        values = [q_previous[j] + self.speed * dt * d for j, d in zip(self.joints, direction)]
        if self.wrap is not None:
            j, at, to = self.wrap
            k = self.joints.index(j)
            if values[k] >= at:
                values[k] = to
        return values


def read_travel(table: Table, robot: Robot, motions: Mapping[str, JointMotion]) -> Travel:
    """The ``[travel]`` table; its translation joints must not also be in
    ``[prescribed]`` (``motions``)."""
    table.allow("speed", "x", "y", "z", "yaw", "pitch", "wrap")
    index = {key: table.resolve(key, robot.joint_index) for key in ("x", "y", "z", "yaw", "pitch")}
    moved = [index[key] for key in "xyz"]
    names = robot.joint_names
    keys = list(index)
    for i, key in enumerate(keys):
        for other in keys[:i]:
            if index[key] == index[other]:
                # One joint cannot take two displacements (or turn the heading it moves
                # along): one of them would be lost every step.
                raise table.error(
                    key,
                    f"{names[index[key]]!r} is also {other}; x, y, z, yaw and pitch must be "
                    "five different joints",
                )
    wrap = None
    if table.has("wrap"):
        w = table.table("wrap")
        w.allow("joint", "at", "to")
        joint = w.resolve("joint", robot.joint_index)
        if joint not in moved:
            travelling = [names[j] for j in moved]
            raise w.error("joint", f"{names[joint]!r} is not moved by the travel: {travelling}")
        at, to = w.number("at"), w.number("to")
        if not to < at:
            raise w.error("to", f"must be below at ({at:g}) to jump back, got {to:g}")
        wrap = (joint, at, to)
    for key in "xyz":
        if names[index[key]] in motions:
            raise table.error(
                key, f"{names[index[key]]!r} is prescribed twice (also in [prescribed])"
            )
    return Travel(
        table.number("speed"), (moved[0], moved[1], moved[2]), index["yaw"], index["pitch"], wrap
    )
