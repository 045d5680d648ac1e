"""Distances between the collision shapes of different legs, and to the board.

The controller does not avoid collisions; this measures, after a run, how close the
legs came to each other and the right legs to the board (MuJoCo's distance queries on
the model's collision shapes).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import mujoco
import numpy as np

from ..model.robot import Robot

__all__ = ["Clearance"]


class Clearance:
    """Smallest distances between groups of collision shapes.

    Parameters
    ----------
    robot
        The robot whose collision shapes are measured.
    legs
        Leg name prefixes: a body ``{leg}_*`` belongs to leg ``leg``.
    board
        Name of the board's body.
    board_legs
        The legs whose distance to the board is measured (the skating ones).
    max_distance
        Distances beyond this are reported as this (m): MuJoCo stops looking there.
    """

    def __init__(
        self,
        robot: Robot,
        legs: Sequence[str] = ("front_left", "front_right", "rear_left", "rear_right"),
        board: str = "board",
        board_legs: Sequence[str] = ("front_right", "rear_right"),
        max_distance: float = 1.0,
    ) -> None:
        self.robot = robot
        m = robot.mj_model
        self.max_distance = float(max_distance)
        colliding = np.flatnonzero((m.geom_contype != 0) | (m.geom_conaffinity != 0))
        body_name = [m.body(m.geom_bodyid[g]).name for g in colliding]
        groups = {
            leg: [g for g, b in zip(colliding, body_name) if b.startswith(leg + "_")]
            for leg in legs
        }
        board_geoms = [g for g, b in zip(colliding, body_name) if b == board]
        self.leg_pairs = [
            (a, b) for la, lb in combinations(legs, 2) for a in groups[la] for b in groups[lb]
        ]
        self.board_pairs = [(a, b) for leg in board_legs for a in groups[leg] for b in board_geoms]
        self._data = mujoco.MjData(m)

    def at(self, q: np.ndarray) -> dict[str, float]:
        """Smallest leg-to-leg and right-leg-to-board distances at one configuration."""
        m, d = self.robot.mj_model, self._data
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        result = {}
        for key, pairs in (("legs", self.leg_pairs), ("right_legs_board", self.board_pairs)):
            best = self.max_distance
            for a, b in pairs:
                distance = mujoco.mj_geomDistance(m, d, int(a), int(b), self.max_distance, None)
                best = min(best, distance)
            result[key] = float(best)
        return result

    def over(self, qs: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`at` for every row of ``qs``, as arrays."""
        rows = [self.at(q) for q in qs]
        return {key: np.array([r[key] for r in rows]) for key in ("legs", "right_legs_board")}
