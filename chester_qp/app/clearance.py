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

import math
from collections.abc import Mapping, Sequence
from itertools import combinations

import mujoco
import numpy as np

from ..constraints.collision_avoidance import CollisionAvoidance
from ..errors import InvalidInputError
from ..jit import kernel
from ..model.collision import collision_geoms, select_geoms
from ..model.native import ANALYTIC_SHAPES, address, distance_function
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
# The kinds of shapes pair_bounds knows the shadows of (any other kind is 0).
SPHERE, BOX = 1, 2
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
        # The keys whose every pair is of analytic shapes: measured by MuJoCo's C
        # function in a compiled loop (the others through the bindings, which turn
        # MuJoCo's errors into exceptions).
        self._native_keys = {
            key
            for key, (a, b) in self._pair_arrays.items()
            if {int(t) for t in m.geom_type[np.concatenate([a, b])]} <= ANALYTIC_SHAPES
        }
        # What the pairs' bounds read of every shape (pair_bounds): its kind, half
        # sizes, bounding radius and the radius of a ball inside it about its centre.
        kinds = np.zeros(m.ngeom, dtype=np.int64)
        kinds[m.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE] = SPHERE
        kinds[m.geom_type == mujoco.mjtGeom.mjGEOM_BOX] = BOX
        inner = np.where(kinds == SPHERE, m.geom_size[:, 0], 0.0)
        inner = np.where(kinds == BOX, m.geom_size.min(axis=1), inner)
        self._shapes = (
            kinds, np.ascontiguousarray(m.geom_size, dtype=float),
            np.ascontiguousarray(m.geom_rbound, dtype=float), inner,
        )  # fmt: skip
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

        Two shapes are no nearer than a lower bound of their distance
        (:func:`pair_bounds`: their centres' distance less their bounding spheres'
        radii, raised where it may matter by the shapes' projections on a few axes).
        The bounds of every pair at every row are computed at once (one kinematics
        per row for the centres); then, row by row, the pairs are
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
        plans = []
        out = {key: np.full(count, self.max_distance) for key in self.keys}
        kinds, sizes, radius, inner = self._shapes
        native = distance_function()
        for key in self.keys:
            a, b = self._pair_arrays[key]
            if a.size == 0:
                continue
            bound = np.empty((count, a.size))
            pair_bounds(centres, axes, a, b, kinds, sizes, radius, inner, bound)
            order = np.argsort(bound, axis=1, kind="stable")
            low = np.take_along_axis(bound, order, axis=1) - _BOUND_SLACK
            if native is not None and key in self._native_keys:
                # Every row of the key in one compiled call: the same queries, in
                # the same order, of the same function.
                nearest_pairs(
                    native, address(m), address(d), geom_xpos, geom_xmat, centres, axes,
                    a, b, order, low, self.max_distance, out[key],
                )  # fmt: skip
                continue
            # Every row's first pairs as numbers at once: most rows need no more.
            first = (order[:, :_PAIRS_AT_ONCE].tolist(), low[:, :_PAIRS_AT_ONCE].tolist())
            plans.append((out[key], a.tolist(), b.tolist(), order, low, *first))
        if not plans:
            return out
        distance, limit = mujoco.mj_geomDistance, self.max_distance
        for k in range(count):
            geom_xpos[:] = centres[k]
            geom_xmat[:] = axes[k]
            for values, a_list, b_list, order, low, first_pairs, first_lows in plans:
                best, start, size = limit, 0, len(a_list)
                # The row's pairs nearest bound first, a few at a time: a row is
                # settled after a handful of its pairs, so only those become numbers.
                pairs, lows = first_pairs[k], first_lows[k]
                while True:
                    for j, bound_j in zip(pairs, lows):
                        if bound_j >= best:
                            break
                        best = min(best, distance(m, d, a_list[j], b_list[j], limit, None))
                    else:
                        start += _PAIRS_AT_ONCE
                        if start < size:
                            stop = start + _PAIRS_AT_ONCE
                            pairs, lows = order[k, start:stop].tolist(), low[k, start:stop].tolist()
                            continue
                    break
                values[k] = best
        return out


@kernel
def nearest_pairs(
    distance, model, data, geom_xpos, geom_xmat, centres, axes, a, b, order, low, limit, values
):
    """The smallest distance of the pairs ``a[j]``, ``b[j]`` at every row ``k``, into
    ``values[k]``: the row's shapes' poses (``centres[k]``, ``axes[k]``) put into the
    data's (``geom_xpos``, ``geom_xmat``: views of the data at ``data``), then its
    pairs measured in the order ``order[k]`` (nearest bound first) by ``distance``
    (:func:`~chester_qp.model.native.distance_function`, at most ``limit``) until
    the next pair's bound, ``low[k]`` (sorted, less the slack), is no nearer than the
    smallest distance so far; as :meth:`Clearance._measure` measures a row in Python."""
    rows, size = order.shape
    for k in range(rows):
        geom_xpos[:] = centres[k]
        geom_xmat[:] = axes[k]
        best = limit
        for p in range(size):
            if low[k, p] >= best:
                break
            j = order[k, p]
            found = distance(model, data, a[j], b[j], limit, 0)
            if found < best:  # min(best, found), as Python's min keeps the first
                best = found
        values[k] = best


@kernel
def pair_bounds(centres, axes, a, b, kinds, sizes, radius, inner, bound):
    r"""Lower bounds of the distances between the shapes ``a[p]`` and ``b[p]`` at
    every row ``k`` of their poses (``centres`` and ``axes``: MuJoCo's ``geom_xpos``
    and ``geom_xmat`` of each row), into ``bound[k, p]``.

    Every pair's bound starts as its centres' distance less its bounding radii,

    .. math:: \beta = \lVert d \rVert - \rho_a - \rho_b,\qquad d = c_b - c_a

    (:math:`-\infty` where a radius is 0: an unbounded shape, a plane). Where both
    shapes are spheres or boxes (``kinds``: ``SPHERE``, ``BOX``, else 0) and the
    pair may hold its row's smallest distance (:math:`\beta` below the row's cap,
    the least over its pairs of :math:`\lVert d \rVert - \iota_a - \iota_b`, with
    :math:`\iota` the radius of a ball inside the shape about its centre, so that
    the row's smallest distance is at most the cap), it is raised to

    .. math:: \max_{n}\; |n \cdot d| - h_a(n) - h_b(n)

    over the centres' line and the boxes' face normals, with :math:`h(n) = r` for a
    sphere and :math:`h(n) = \sum_i s_i |n \cdot u_i|` for a box of half sizes
    :math:`s_i` along its axes :math:`u_i`: two convex shapes are at least as far
    apart (or, overlapping, at most as deep) as their shadows on any line. Only the
    measuring effort depends on the cap: every bound is one.
    """
    rows, pairs = bound.shape
    for k in range(rows):
        cap = np.inf
        for p in range(pairs):
            ga, gb = a[p], b[p]
            d0 = centres[k, gb, 0] - centres[k, ga, 0]
            d1 = centres[k, gb, 1] - centres[k, ga, 1]
            d2 = centres[k, gb, 2] - centres[k, ga, 2]
            gap = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if radius[ga] == 0.0 or radius[gb] == 0.0:
                bound[k, p] = -np.inf
            else:
                bound[k, p] = gap - radius[ga] - radius[gb]
            cap = min(cap, gap - inner[ga] - inner[gb])
        for p in range(pairs):
            ga, gb = a[p], b[p]
            if bound[k, p] >= cap or kinds[ga] == 0 or kinds[gb] == 0:
                continue
            bound[k, p] = max(bound[k, p], _shadows(centres[k], axes[k], ga, gb, kinds, sizes))


@kernel
def _shadows(centres, axes, ga, gb, kinds, sizes):
    """The largest gap between the shadows of shapes ``ga`` and ``gb`` (spheres or
    boxes) on their centres' line and on the boxes' face normals (see
    :func:`pair_bounds`); ``centres`` and ``axes`` of one row. (The shapes' numbers
    are read once into scalars: the calls that reach along each line take no array.)"""
    d0 = centres[gb, 0] - centres[ga, 0]
    d1 = centres[gb, 1] - centres[ga, 1]
    d2 = centres[gb, 2] - centres[ga, 2]
    ka, a0, a1, a2 = kinds[ga], sizes[ga, 0], sizes[ga, 1], sizes[ga, 2]
    kb, b0, b1, b2 = kinds[gb], sizes[gb, 0], sizes[gb, 1], sizes[gb, 2]
    A, B = axes[ga], axes[gb]
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = A[0], A[1], A[2], A[3], A[4], A[5], A[6], A[7], A[8]
    q0, q1, q2, q3, q4, q5, q6, q7, q8 = B[0], B[1], B[2], B[3], B[4], B[5], B[6], B[7], B[8]
    gap = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    best = -np.inf
    if gap > 0.0:
        n0, n1, n2 = d0 / gap, d1 / gap, d2 / gap
        best = gap - _reach(n0, n1, n2, ka, a0, a1, a2, p0, p1, p2, p3, p4, p5, p6, p7, p8)
        best -= _reach(n0, n1, n2, kb, b0, b1, b2, q0, q1, q2, q3, q4, q5, q6, q7, q8)
    for box in range(2):
        if (ka if box == 0 else kb) != BOX:
            continue
        U = A if box == 0 else B
        for j in range(3):
            n0, n1, n2 = U[j], U[3 + j], U[6 + j]
            shadow = abs(n0 * d0 + n1 * d1 + n2 * d2)
            shadow -= _reach(n0, n1, n2, ka, a0, a1, a2, p0, p1, p2, p3, p4, p5, p6, p7, p8)
            shadow -= _reach(n0, n1, n2, kb, b0, b1, b2, q0, q1, q2, q3, q4, q5, q6, q7, q8)
            best = max(best, shadow)
    return best


@kernel
def _reach(n0, n1, n2, kind, s0, s1, s2, u0, u1, u2, u3, u4, u5, u6, u7, u8):
    """How far a shape reaches from its centre along the unit vector ``n``: a
    sphere's radius ``s0``, or a box's ``Σ s_i |n · u_i|`` (half sizes ``s``, axes
    ``u_i``: the columns of its row-major matrix ``u``)."""
    if kind == SPHERE:
        return s0
    x = s0 * abs(n0 * u0 + n1 * u3 + n2 * u6)
    y = s1 * abs(n0 * u1 + n1 * u4 + n2 * u7)
    return x + y + s2 * abs(n0 * u2 + n1 * u5 + n2 * u8)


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
