"""Distances between the collision shapes of different legs, and to the board, and
between the pairs a collision avoidance guards.

This measures, after a run, how close the legs came to each other and the skating
legs to the board (MuJoCo's distance queries on the model's collision shapes); a
controller keeps them apart with :class:`~chester_qp.CollisionAvoidance`, which
selects a leg's shapes the same way (``"{leg}_*"``). For a run with avoidance, the
smallest distance of its guarded pairs is measured too, and :func:`guard_figures`
counts the measured steps where a pair was closer than its ``min_distance``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import combinations

import mujoco
import numpy as np

from ..constraints.collision_avoidance import CollisionAvoidance
from ..errors import InvalidInputError
from ..model.collision import collision_geoms, select_geoms
from ..model.robot import Robot

__all__ = ["GUARD_PREFIX", "Clearance", "guard_figures"]

#: Prefix of the clearance key of a collision avoidance's guarded pairs:
#: ``"guarded:{name}"``.
GUARD_PREFIX = "guarded:"
# A step counts as under the minimum only beyond the solver's tolerance: the damper
# lets a pair settle at min_distance, where round-off puts it a hair either side.
_UNDER_TOL = 1e-6  # m
# How far a pair's bound (centres' distance less bounding radii) may err by round-off:
# a pair is left out only when its bound exceeds the smallest distance by more.
_BOUND_SLACK = 1e-9  # m
# Pairs of a row taken from its bound-sorted arrays at a time while it is measured.
_PAIRS_AT_ONCE = 8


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
    guards
        Collision avoidances of the run (constraints or tasks): the smallest distance
        of each one's pairs is measured as ``"guarded:{name}"``, and
        :attr:`min_distances` holds each one's ``min_distance``.

    Raises
    ------
    InvalidInputError
        No legs (and no guards), a leg without collision shapes, a board leg that is
        not a leg, board legs without a board, a board without collision shapes, or
        two guards of one name.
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
        guards: Sequence[CollisionAvoidance] = (),
    ) -> None:
        self.robot = robot
        m = robot.mj_model
        self.max_distance = float(max_distance)
        if isinstance(legs, str) or not (legs or guards):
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
        #: The distances measured: ``"legs"`` (when legs are given), ``"board"`` when
        #: there is a board, and ``"guarded:{name}"`` for every guard.
        keys = ([] if not legs else ["legs"]) + ([] if board is None else ["board"])
        self.guards = {f"{GUARD_PREFIX}{guard.name}": guard for guard in guards}
        if len(self.guards) < len(guards):
            names = [guard.name for guard in guards]
            raise InvalidInputError(f"clearance: collision avoidances share a name: {names}")
        # The guards' pairs, measured as the legs' are (no broad phase: its scratch
        # arrays are the controller's, and a checker may serve several threads).
        self.guard_pairs = {
            key: [(int(a), int(b)) for a, b in guard.bind(m).pairs]
            for key, guard in self.guards.items()
        }
        self.keys = tuple(keys) + tuple(self.guards)
        pairs_of = {"legs": self.leg_pairs, "board": self.board_pairs, **self.guard_pairs}
        self._pair_arrays = {
            key: (
                np.array([p[0] for p in pairs_of[key]], dtype=int),
                np.array([p[1] for p in pairs_of[key]], dtype=int),
            )
            for key in self.keys
        }
        #: ``min_distance`` (m) of every guard, by its key.
        self.min_distances = {key: guard.min_distance for key, guard in self.guards.items()}

    def at(self, q: np.ndarray, data: mujoco.MjData | None = None) -> dict[str, float]:
        """Smallest distances at one configuration: ``"legs"``, between shapes of
        different legs, and ``"board"``, from the board legs' shapes to the board's.

        ``data`` is the MuJoCo data to pose (default: a new one); each call has its
        own, so that runs in several threads may share one checker."""
        rows = self._measure(np.asarray(q, dtype=float)[None, :], data)
        return {key: float(values[0]) for key, values in rows.items()}

    def over(
        self,
        qs: np.ndarray,
        data: mujoco.MjData | None = None,
        posed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """:meth:`at` for every row of ``qs``, as arrays; ``data`` as :meth:`at`'s (a
        caller that has one for the model spares making one).

        ``posed`` is ``(centres, axes, done)``: the collision shapes' world positions
        ``(rows, ngeom, 3)`` and axes ``(rows, ngeom, 9)`` (MuJoCo's ``geom_xpos`` and
        ``geom_xmat``) at the rows of ``qs`` where ``done`` is true, which a caller
        that has posed them already (a run's record) gives so that those rows are
        not posed again; the arrays are filled in at the other rows. The distances
        are the same as without.
        """
        return self._measure(np.asarray(qs, dtype=float), data, posed)

    def _measure(
        self,
        qs: np.ndarray,
        data: mujoco.MjData | None,
        posed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """The smallest distance of every group of pairs at every row of ``qs``, each
        at most :attr:`max_distance`.

        Two shapes are no nearer than their centres' distance less their bounding
        spheres' radii. The bounds of every pair at every row are computed at once
        (one kinematics per row for the centres); then, row by row, the pairs are
        measured nearest bound first, and the rest left out once their bound exceeds
        the smallest distance found by more than :data:`_BOUND_SLACK` (the bound's
        round-off): the smallest of the pairs measured is the smallest of all,
        exactly.
        """
        m = self.robot.mj_model
        d = mujoco.MjData(m) if data is None else data
        count = len(qs)
        # Every row's shapes posed once: their positions give the bounds, and with
        # their axes they are all the distance queries read of the data (a row is
        # measured by putting them back, not by posing it again).
        if posed is None:
            centres, axes = np.empty((count, m.ngeom, 3)), np.empty((count, m.ngeom, 9))
            unposed = range(count)
        else:
            centres, axes, done = posed
            unposed = np.flatnonzero(~done[:count]).tolist()
        qpos, geom_xpos, geom_xmat = d.qpos, d.geom_xpos, d.geom_xmat  # views, read once
        kinematics = mujoco.mj_kinematics
        for k in unposed:
            qpos[:] = qs[k]
            kinematics(m, d)
            centres[k] = geom_xpos
            axes[k] = geom_xmat
        radius = m.geom_rbound
        plans = []
        out = {key: np.full(count, self.max_distance) for key in self.keys}
        for key in self.keys:
            a, b = self._pair_arrays[key]
            if a.size == 0:
                continue
            gap = np.linalg.norm(centres[:, a] - centres[:, b], axis=2)
            bound = gap - radius[a] - radius[b]
            # A radius of 0 is an unbounded shape (a plane): no bound.
            bound[:, (radius[a] == 0) | (radius[b] == 0)] = -np.inf
            order = np.argsort(bound, axis=1, kind="stable")
            low = np.take_along_axis(bound, order, axis=1) - _BOUND_SLACK
            plans.append((out[key], a.tolist(), b.tolist(), order, low))
        if not plans:
            return out
        distance, limit = mujoco.mj_geomDistance, self.max_distance
        for k in range(count):
            geom_xpos[:] = centres[k]
            geom_xmat[:] = axes[k]
            for values, a_list, b_list, order, low in plans:
                best, start, size = limit, 0, len(a_list)
                # The row's pairs nearest bound first, a few at a time: a row is
                # settled after a handful of its pairs, so only those become numbers.
                while start < size:
                    stop = start + _PAIRS_AT_ONCE
                    for j, bound_j in zip(
                        order[k, start:stop].tolist(), low[k, start:stop].tolist()
                    ):
                        if bound_j >= best:
                            break
                        best = min(best, distance(m, d, a_list[j], b_list[j], limit, None))
                    else:
                        start = stop
                        continue
                    break
                values[k] = best
        return out


def guard_figures(
    clearance: Mapping[str, np.ndarray], min_distances: Mapping[str, float]
) -> dict[str, dict[str, float | int]]:
    """Per guard, how close its pairs came and how often closer than its minimum.

    Parameters
    ----------
    clearance
        The measured smallest distances (m) by key (:meth:`Clearance.over`).
    min_distances
        ``min_distance`` (m) by guard key (:attr:`Clearance.min_distances`).

    Returns
    -------
    dict
        ``{name: {"min_distance_m", "smallest_m", "steps_under", "steps_measured"}}``
        for every guard measured (named without the ``"guarded:"`` prefix):
        ``steps_under`` counts the measured steps where some pair was closer than
        ``min_distance`` by more than 1 µm.
    """
    out: dict[str, dict[str, float | int]] = {}
    for key, minimum in min_distances.items():
        distances = np.asarray(clearance.get(key, np.zeros(0)), dtype=float)
        if not distances.size:
            continue
        out[key.removeprefix(GUARD_PREFIX)] = {
            "min_distance_m": float(minimum),
            "smallest_m": float(distances.min()),
            "steps_under": int(np.count_nonzero(distances < minimum - _UNDER_TOL)),
            "steps_measured": int(distances.size),
        }
    return out
