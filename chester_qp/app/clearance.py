"""Distances between the collision shapes of different legs, and to the board.

This measures, after a run, how close the legs came to each other and the skating
legs to the board (MuJoCo's distance queries on the model's collision shapes); a
controller keeps them apart with :class:`~chester_qp.CollisionAvoidance`, which
selects a leg's shapes the same way (``"{leg}_*"``).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import mujoco
import numpy as np

from ..errors import InvalidInputError
from ..model.collision import collision_geoms, select_geoms
from ..model.robot import Robot

__all__ = ["Clearance"]


class Clearance:
    """Smallest distances between the legs' collision shapes, and from some legs to a
    board.

    Which bodies make a leg and which legs skate beside the board are the scenario's
    to say (its ``[summary]`` table: ``clearance_legs``, ``clearance_board``,
    ``clearance_board_legs``).

    Parameters
    ----------
    robot
        The robot whose collision shapes are measured.
    legs
        Leg name prefixes: a body ``{leg}_*`` belongs to leg ``leg``. Shapes of
        different legs are measured against each other.
    board
        Name of the board's body, or None to measure between the legs only.
    board_legs
        The legs (of ``legs``) whose distance to the board is measured.
    max_distance
        Distances beyond this are given as this (m): MuJoCo stops looking there.

    Raises
    ------
    InvalidInputError
        No legs, a leg without collision shapes, a board leg that is not a leg, board
        legs without a board, or a board without collision shapes.
    UnknownNameError
        A board that is no body of the robot.
    """

    def __init__(
        self,
        robot: Robot,
        legs: Sequence[str],
        board: str | None = None,
        board_legs: Sequence[str] = (),
        max_distance: float = 1.0,
    ) -> None:
        self.robot = robot
        m = robot.mj_model
        self.max_distance = float(max_distance)
        if isinstance(legs, str) or not legs:
            raise InvalidInputError(f"clearance: give the legs as a list of names, got {legs!r}")
        # The legs are selected as collision avoidance selects them: bodies {leg}_*.
        groups = {}
        for leg in legs:
            try:
                groups[leg] = select_geoms(m, f"{leg}_*")
            except InvalidInputError:
                raise InvalidInputError(
                    f"clearance: leg {leg!r} has no collision shape (no body {leg}_… has one)"
                ) from None
        for leg in board_legs:
            if leg not in groups:
                raise InvalidInputError(
                    f"clearance: board leg {leg!r} is not one of the legs {list(legs)}"
                )
        self.leg_pairs = [
            (a, b) for la, lb in combinations(legs, 2) for a in groups[la] for b in groups[lb]
        ]
        self.board_pairs: list[tuple[int, int]] = []
        if board is None:
            if board_legs:
                raise InvalidInputError("clearance: board legs are given but no board")
        else:
            board_body = robot.body_id(board)
            board_geoms = [g for g in collision_geoms(m) if m.geom_bodyid[g] == board_body]
            if not board_geoms:
                raise InvalidInputError(f"clearance: the board {board!r} has no collision shape")
            self.board_pairs = [
                (a, b) for leg in board_legs for a in groups[leg] for b in board_geoms
            ]
        #: The distances measured: ``"legs"``, and ``"board"`` when there is a board.
        self.keys = ("legs",) if board is None else ("legs", "board")

    def at(self, q: np.ndarray, data: mujoco.MjData | None = None) -> dict[str, float]:
        """Smallest distances at one configuration: ``"legs"``, between shapes of
        different legs, and ``"board"``, from the board legs' shapes to the board's.

        ``data`` is the MuJoCo data to pose (default: a new one); each call has its
        own, so that runs in several threads may share one checker."""
        m = self.robot.mj_model
        d = mujoco.MjData(m) if data is None else data
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        result = {}
        for key, pairs in zip(self.keys, (self.leg_pairs, self.board_pairs)):
            best = self.max_distance
            for a, b in pairs:
                distance = mujoco.mj_geomDistance(m, d, int(a), int(b), self.max_distance, None)
                best = min(best, distance)
            result[key] = float(best)
        return result

    def over(self, qs: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`at` for every row of ``qs``, as arrays."""
        data = mujoco.MjData(self.robot.mj_model)
        rows = [self.at(q, data) for q in qs]
        return {key: np.array([r[key] for r in rows]) for key in self.keys}
