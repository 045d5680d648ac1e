r"""Strict and weighted priorities over least-squares levels, with hard inequalities.

The unknown is :math:`y`; level :math:`k` asks :math:`M_k y \approx b_k`; every level
must satisfy :math:`l \le C y \le h`.

**Strict** (:func:`solve_cascade`): level :math:`k` is solved only among the
solutions that keep what every higher level achieved. The freedom left is kept as
:math:`y = y_p + N u` with :math:`N` an orthonormal basis, so that each level's QP is

.. math:: \min_u \tfrac12\|M_k (y_p + N u) - b_k\|^2 + \tfrac12 \varepsilon_k \|u\|^2
          \quad\text{s.t.}\quad l - C y_p \le C N u \le h - C y_p

after which :math:`N` shrinks to the directions along which the level's rows are weak
(singular values :math:`\sigma \le \sigma_0 = \sqrt{\varepsilon_k}`, found by an
eigensolve of :math:`(M_k N)^T M_k N`, or ruled out by a Cholesky test): the task value
:math:`M_k y` is what is kept, not :math:`y`, so a direction that level :math:`k`
cannot use (a singular Jacobian) stays free for the levels below, which pay
:math:`\tfrac12 \sigma^2/(\sigma_0^2 - \sigma^2)\,u^2` for using it, so that a direction
is handed down smoothly as it weakens. Near a singularity, then, a lower level may
change a higher one's value by up to that price: that is what keeps both from taking
turns. There are never dependent equalities for a backend to refuse, and every QP
below the first is feasible (:math:`u = 0`).

**Inequality rows** (Kanoun, Lamiraux & Wieber 2011): a level may also ask
:math:`lo_k \le G_k y \le hi_k`. Its QP then has a slack :math:`w` per row,

.. math:: \min_{u, w} \tfrac12\|M_k (y_p + N u) - b_k\|^2 + \tfrac12 \varepsilon_k \|u\|^2
          + \tfrac12 \|w\|^2 \quad\text{s.t.}\quad
          lo_k - w \le G_k (y_p + N u) \le hi_k + w

(and the hard inequalities): the rows are met where they can be, and where they cannot,
their violation is the least the levels above allow. The rows then join the hard
inequalities of every level below with the violation :math:`v` the level accepted,
:math:`lo_k - v \le G_k y \le hi_k + v`: a met bound stays met, an accepted violation
does not grow. :math:`N` shrinks for the level's equality rows only.

**Weighted** (:func:`solve_weighted_rows`): one QP with the cost
:math:`\sum_k \tfrac12 w_k^2 (\|M_k y - b_k\|^2 + \|s_k\|^2) + \tfrac12 \varepsilon \|y\|^2`,
:math:`s_k` the slacks of level :math:`k`'s inequality rows,
:math:`lo_k - s_k \le G_k y \le hi_k + s_k`: a penalty on their violation at the level's
weight.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from typing import NamedTuple

import numpy as np

from ..errors import SolverError
from ..kernels import (
    box_columns,
    free_minimiser,
    hand_down,
    hand_down_rows,
    level_cost,
    normal_equations,
    restrict_level,
)
from ..solvers import QPBackend
from .active_set import WorkingSet, dense_qp, warm_dense_qp
from .cascade_kernel import cascade_levels, cascade_stop, cascade_stop_size, keep_freedom
from .wanted_change import floor_weak_directions
from .weighted_kernel import weighted_qp

__all__ = [
    "CompiledCascade",
    "CompiledWeighted",
    "HierarchyResult",
    "Level",
    "bound_violation",
    "solve_cascade",
    "solve_weighted_rows",
]

# Keeps every level's Hessian positive definite when ε = 0 (a backend may refuse a
# semi-definite one); far below any task's scale.
_REGULARISATION = 1e-12

_NO_PENALTY = np.zeros((0, 0))


_IDENTITY = np.zeros((0, 0))  # stands for N = I (nothing fixed yet) in hand_down
_NO_VALUES = np.zeros(0)  # the bounds of a hierarchy without bounds
_NO_BOX = np.zeros(0, dtype=np.int64)  # cascade_levels then finds C's box columns itself
_NO_ROWS = np.zeros((0, 0))  # the rows of a QP without inequalities (C.shape[0] == 0)


class Level(NamedTuple):
    """One priority level: rows ``M`` and wanted values ``b`` of ``M y ≈ b``, and
    inequality rows ``lo ≤ G y ≤ hi`` (``G=None`` for none; ``∓inf`` for a side
    without a bound)."""

    M: np.ndarray
    b: np.ndarray
    G: np.ndarray | None = None
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None

    @property
    def has_bounds(self) -> bool:
        """Whether the level has inequality rows."""
        return self.G is not None and self.G.shape[0] > 0

    def bound_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(G, lo, hi)``, or ``None`` for a level without inequality rows."""
        if self.G is None or self.lo is None or self.hi is None or not self.G.shape[0]:
            return None
        return self.G, self.lo, self.hi


def bound_violation(Gy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """How far every row of ``G y`` lies outside ``[lo, hi]`` (0 inside)."""
    return np.maximum(np.maximum(lo - Gy, Gy - hi), 0.0)


@dataclass
class HierarchyResult:
    """Solution of a hierarchy: ``y``, the dimension of the freedom each level was
    solved in, time spent in QPs, the backend that took over from the first, the
    levels no backend solved (they kept the higher levels' answer), and, computed
    when first read, the residual ``‖M_k y − b_k‖`` of every level (from ``levels``,
    or from ``stacked``: all levels' ``M`` and ``b`` in one and each level's rows)."""

    y: np.ndarray
    freedom: list[int] = field(default_factory=list)
    solve_times: list[float] = field(default_factory=list)
    fallback_used: str | None = None
    unsolved: list[int] = field(default_factory=list)
    levels: Sequence[Level] = field(default_factory=list, repr=False)
    stacked: tuple[np.ndarray, np.ndarray, Sequence[slice]] | None = field(default=None, repr=False)
    bounds: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = field(
        default_factory=list, repr=False
    )

    def violations(self) -> list[np.ndarray]:
        """Every level's inequality rows' violation at the final ``y`` (empty for a
        level without them)."""
        out = []
        for rows in self.bounds or [None] * len(self.freedom):
            if rows is None:
                out.append(np.zeros(0))
                continue
            G, lo, hi = rows
            out.append(bound_violation(G @ self.y, lo, hi))
        return out

    @cached_property
    def residuals(self) -> np.ndarray:
        """``‖M_k y − b_k‖`` of every level at the final ``y``."""
        if self.stacked is not None:
            M, b, slices = self.stacked
            misfit = M @ self.y - b
            return np.array([_norm(misfit[s]) for s in slices])
        return np.array([_norm(level.M @ self.y - level.b) for level in self.levels])


def _solve_qp(
    backends: Sequence[QPBackend],
    level: int,
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    working: WorkingSet | None = None,
) -> tuple[np.ndarray, str | None]:
    """Solve with the first backend; on failure try the others in turn.

    An exact first backend (:attr:`~chester_qp.solvers.QPBackend.exact`) is not
    called when the compiled dual active-set method
    (:func:`~chester_qp.control.active_set.dense_qp`) solves the QP: its answer is the
    unconstrained minimiser when that meets every bound, else a point that passed its
    KKT check; either is the QP's unique minimiser, the backend's answer too. On real
    robots most levels of most steps have no active bound and the others a few: a
    Cholesky factorisation and a few small solves cost a fraction of a QP solver's
    call. The backend is called when it reports a failure. ``working`` keeps the
    rows held at a bound from one call to the next
    (:func:`~chester_qp.control.active_set.warm_dense_qp`), for a QP whose rows keep
    their meaning from step to step."""
    if backends[0].exact:
        free = np.empty(g.size)
        if C is None:
            if free_minimiser(H, g, _NO_ROWS, _NO_VALUES, _NO_VALUES, free):
                return free, None
        elif working is not None:
            sides = working.sides(C.shape[0])
            if warm_dense_qp(H, g, C, lower, upper, 0, free, _NO_VALUES, sides) >= 0:
                return free, None
        elif dense_qp(H, g, C, lower, upper, 0, free, _NO_VALUES) >= 0:  # no multipliers
            return free, None
    return _backend_solve(backends, level, H, g, C, lower, upper)


def _backend_solve(
    backends: Sequence[QPBackend],
    level: int,
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
) -> tuple[np.ndarray, str | None]:
    """:func:`_solve_qp`'s backends, in turn, until one solves the QP."""
    failures = []
    for i, backend in enumerate(backends):
        try:
            u = backend.solve(H, g, C, lower, upper)
        except Exception as error:  # a backend's own error is reported with its name
            failures.append(f"{backend.name} raised {type(error).__name__}: {error}")
            continue
        if u is not None and u.shape == g.shape and math.isfinite(u @ u):
            return u, (backend.name if i > 0 else None)
        failures.append(
            f"{backend.name} returned {'nothing' if u is None else 'a non-finite point'}"
        )
    raise SolverError(
        f"the QP of priority level {level} was not solved: " + "; ".join(failures),
        solver=backends[0].name,
        level=level,
    )


def _norm(v: np.ndarray) -> float:
    return math.sqrt(v @ v)


def solve_cascade(
    levels: Sequence[Level],
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    backends: Sequence[QPBackend],
    damping: Sequence[float] | np.ndarray,
    sv_tolerance: float = 1e-9,
    singular_threshold: Sequence[float] | np.ndarray | None = None,
    level_backends: Sequence[Sequence[QPBackend]] | None = None,
    curvature: Sequence[Sequence[tuple[np.ndarray, float]]] | None = None,
) -> HierarchyResult:
    """Lexicographic least squares: level 0 first, each next level in what is left.

    Parameters
    ----------
    levels
        The levels, highest priority first.
    C, lower, upper
        Hard inequalities ``lower ≤ C y ≤ upper`` (``C=None`` for none).
    backends
        The QP backend, then fall-backs tried in order if it fails.
    damping
        ``ε_k`` of every level: picks the smallest step among equally good ones and
        bounds the step near singular rows.
    sv_tolerance
        Relative floor of the singular threshold: ``σ ≤ sv_tolerance · σ_max`` is
        always weak (at least 1e-8 is used: the precision of σ from σ²).
    singular_threshold
        ``σ₀`` of every level (default ``√ε_k``, where the damping halves a
        direction's gain): directions whose singular value is at or below it are left
        free for lower levels.
    level_backends
        Backends (and fall-backs) of every level, replacing ``backends``: a backend that
        keeps a workspace then keeps one per level.
    curvature
        Every level's curved tasks, ``(their rows in the level, c_t)`` (``None``:
        none): the level's Hessian is at least ``c_t`` along the directions the task's
        rows move weakly (see
        :func:`~.wanted_change.floor_weak_directions`), which keeps a far or
        unreachable goal at a singularity from making the steps overshoot it by turns.

    Returns
    -------
    HierarchyResult
        ``y``, with ``unsolved`` the levels below level 0 that no backend solved.

    Raises
    ------
    SolverError
        If no backend solves level 0, or a level's weak directions cannot be found.
    """
    threshold = np.sqrt(damping) if singular_threshold is None else singular_threshold
    ny = levels[0].M.shape[1] if levels else (C.shape[1] if C is not None else 0)
    if levels and curvature is None and not any(level.has_bounds for level in levels):
        per_level = [backends] * len(levels) if level_backends is None else level_backends
        compiled = CompiledCascade(
            [level.b.size for level in levels], ny, per_level, damping, threshold, sv_tolerance
        )
        return compiled.solve_levels(levels, C, lower, upper)
    y = np.zeros(ny)
    N: np.ndarray | None = None  # None stands for the identity (nothing fixed yet)
    penalty: np.ndarray | None = None  # lower levels' cost of using released directions
    freedom: list[int] = []
    times: list[float] = []
    unsolved: list[int] = []
    fallback = None
    for k, level in enumerate(levels):
        dim = ny if N is None else N.shape[1]
        freedom.append(dim)
        if dim == 0:
            times.append(0.0)
            if level.has_bounds:
                C, lower, upper = _keep_bounds(level, y, C, lower, upper)
            continue
        MN, r, CN, lo, hi = _restrict(level, N, y, C, lower, upper)
        G, H, g = _level_cost(MN, r, damping[k], penalty)
        for rows, c in curvature[k] if curvature is not None else ():
            H = floor_weak_directions(MN[rows], H, c)
        start = time.perf_counter()
        chosen = backends if level_backends is None else level_backends[k]
        if level.has_bounds:
            H, g, CN, lo, hi = _with_slacks(level, N, y, H, g, CN, lo, hi, dim)
        u, used, solved = _solve_level(chosen, k, H, g, CN, lo, hi)
        times.append(time.perf_counter() - start)
        if not solved:
            unsolved.append(k)
        fallback = fallback or used
        u = u[:dim]  # without the slacks
        y = y + (u if N is None else N @ u)
        if level.has_bounds:
            C, lower, upper = _keep_bounds(level, y, C, lower, upper)
            if N is None:  # y has moved: the freedom is no longer "y = 0 and all of it"
                N = np.eye(ny)
        if k + 1 < len(levels) and MN.shape[0]:
            N, penalty = _hand_down(G, MN, threshold[k], sv_tolerance, N, penalty, k)
    # Residuals are those of the final y (lower levels may have moved along directions
    # a level left free), computed when first read.
    bounds = [lv.bound_rows() for lv in levels]
    return HierarchyResult(y, freedom, times, fallback, unsolved, levels, bounds=bounds)


class CompiledCascade:
    """The strict cascade of one stack's levels, prepared once and solved at every step
    in one compiled call (:func:`chester_qp.kernels.cascade_levels`), for levels
    without inequality rows or curvature floors.

    The levels whose QP has no active bound (most, on most steps) are solved inside
    the call; a level with an active bound stops it, is solved by its backends here,
    hands down, and the call goes on from the next level: the same steps as
    :func:`solve_cascade`'s level-by-level loop, to round-off. The levels one call
    solves share its time in ``solve_times``.

    Parameters
    ----------
    level_rows
        Every level's number of rows, highest priority first.
    unknowns
        The size of ``y``.
    backends
        Every level's backends (the first, then fall-backs).
    damping, threshold
        ``ε_k`` and ``σ₀`` of every level.
    sv_tolerance
        See :func:`solve_cascade`.
    fixed_rows
        Whether every step's ``C`` is one array whose rows never change (the joints'
        position bounds): its :func:`~chester_qp.kernels.box_columns` are then found
        at the first step only, and again only for another array (a ``C`` edited in
        place would keep the columns of its first rows: a caller of ``fixed_rows``
        never edits it).
    """

    def __init__(
        self,
        level_rows: Sequence[int],
        unknowns: int,
        backends: Sequence[Sequence[QPBackend]],
        damping: Sequence[float] | np.ndarray,
        threshold: Sequence[float] | np.ndarray,
        sv_tolerance: float,
        fixed_rows: bool = False,
    ) -> None:
        self.count, self.unknowns = len(level_rows), unknowns
        self.starts = np.zeros(self.count + 1, dtype=np.int64)
        self.starts[1:] = np.cumsum(level_rows)
        self.slices = [slice(int(a), int(z)) for a, z in pairwise(self.starts)]
        self.backends = list(backends)
        self.free = np.array([chosen[0].exact for chosen in self.backends])
        self.damping = np.asarray(damping, dtype=float) + _REGULARISATION
        self.threshold = np.asarray(threshold, dtype=float)
        self.sv_tolerance = sv_tolerance
        self._most_rows = max(level_rows, default=0)
        self._no_rows = np.zeros((0, unknowns))
        self._stores = np.empty(0), np.empty(0)
        self._stop = np.empty(0)
        self._working = np.zeros((self.count, 0))
        self._hard_rows = -1  # the stores are sized at the first solve (_resize)
        self._state = np.zeros(2, dtype=np.int64)
        self._freedom = np.full(self.count, -1, dtype=np.int64)
        self._no_bounds = (None,) * self.count  # no level of a compiled cascade has any
        self._fixed_rows = fixed_rows
        self._box_of: tuple[np.ndarray | None, np.ndarray] = (None, _NO_BOX)

    def solve(
        self,
        M: np.ndarray,
        b: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> HierarchyResult:
        """The cascade of the levels stacked in ``M`` and ``b`` (level by level, in
        the order of ``level_rows``) under ``lower ≤ C y ≤ upper`` (``C=None``: none).

        Raises
        ------
        SolverError
            If no backend solves level 0, or a level's weak directions cannot be
            found.
        """
        ny, count = self.unknowns, self.count
        C_, lo, hi = (self._no_rows, _NO_VALUES, _NO_VALUES) if C is None else (C, lower, upper)
        hard_rows = C_.shape[0]
        if hard_rows != self._hard_rows:  # a collision avoidance's rows vary
            self._resize(hard_rows)
        N_store, P_store, stop = self._stores[0], self._stores[1], self._stop
        working = self._working
        box = _NO_BOX
        if self._fixed_rows and C is not None:
            if self._box_of[0] is not C:
                self._box_of = (C, box_columns(C))
            box = self._box_of[1]
        y = np.zeros(ny)
        # The call's state and the levels' freedom, kept from step to step (the call
        # writes both; their start is set here): two new arrays a step cost more than
        # the rest of this method.
        state, freedom = self._state, self._freedom
        state[0], state[1] = -1, 0
        freedom.fill(-1)
        times = [0.0] * count
        unsolved: list[int] = []
        fallback = None
        first = 0
        while first < count:
            start = time.perf_counter()
            try:
                k = cascade_levels(
                    M, b, self.starts, first, y, state, N_store, P_store, C_, lo, hi,
                    self.damping, self.threshold, self.sv_tolerance, self.free, freedom, stop,
                    working, box,
                )  # fmt: skip
            except np.linalg.LinAlgError as error:
                raise _weak_directions_error(int(np.max(freedom)), error) from None
            elapsed = time.perf_counter() - start
            share = elapsed / max(k - first, 1)
            for level in range(first, k):
                times[level] = share
            if k == count:
                break
            first = k + 1
            start = time.perf_counter()
            solved, used = self._stopped_level(
                k, y, state, N_store, P_store, stop, hard_rows, C is not None
            )
            times[k] = time.perf_counter() - start
            fallback = fallback or used
            if not solved:
                unsolved.append(k)
        return HierarchyResult(
            y,
            freedom.tolist(),
            times,
            fallback,
            unsolved,
            stacked=(M, b, self.slices),
            bounds=self._no_bounds,
        )

    def solve_levels(
        self,
        levels: Sequence[Level],
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> HierarchyResult:
        """:meth:`solve` of levels given one by one (without inequality rows)."""
        M = np.concatenate([level.M for level in levels])
        b = np.concatenate([level.b for level in levels])
        result = self.solve(M, b, C, lower, upper)
        result.levels, result.stacked = levels, None
        return result

    def _stopped_level(
        self,
        k: int,
        y: np.ndarray,
        state: np.ndarray,
        N_store: np.ndarray,
        P_store: np.ndarray,
        stop: np.ndarray,
        hard_rows: int,
        bounded: bool,
    ) -> tuple[bool, str | None]:
        """Level ``k``'s QP, where the compiled call stopped, by its backends (with
        the ``hard_rows`` hard inequalities if ``bounded``), and ``y`` and the stores
        moved on past it: ``(solved, fall-back used)``."""
        ny = self.unknowns
        identity = state[0] < 0
        dim = ny if identity else int(state[0])
        rows = self.starts[k + 1] - self.starts[k]
        H, g, CN, lo, hi, MN, G = cascade_stop(stop, dim, hard_rows, rows)
        u, used, solved = _solve_level(self.backends[k], k, H, g, CN if bounded else None, lo, hi)
        if identity:
            y += u
        else:
            y += N_store[: ny * dim].reshape(ny, dim) @ u
        if k + 1 < self.count and rows:
            priced = int(state[1])
            N, penalty = _hand_down(
                G, MN, self.threshold[k], self.sv_tolerance,
                None if identity else N_store[: ny * dim].reshape(ny, dim).copy(),
                P_store[: priced * priced].reshape(priced, priced).copy() if priced else None,
                k,
            )  # fmt: skip
            keep_freedom(N, penalty, state, N_store, P_store)
        return solved, used

    def _resize(self, hard_rows: int) -> None:
        """The stores of the freedom and price, the stopped level's pieces and every
        level's working set (the rows held at a bound in its last answer, the start of
        its next QP) for this step's number of hard inequalities: the working sets
        start cold (all 0) when that number changed."""
        ny = self.unknowns
        size = cascade_stop_size(ny, hard_rows, self._most_rows)
        if self._stop.size < size:
            self._stop = np.empty(size)
        if self._stores[0].size < ny * ny:
            self._stores = np.empty(ny * ny), np.empty(ny * ny)
        self._working = np.zeros((self.count, hard_rows))
        self._hard_rows = hard_rows


def _slack_rows(
    Gu: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Rows of :math:`lo - w \le G u \le hi + w` over :math:`(u, w)`, one slack per
    row: :math:`G u + w \ge lo` where :math:`lo` is finite, :math:`G u - w \le hi`
    where :math:`hi` is; returns the rows and their two-sided bounds."""
    m = Gu.shape[0]
    below, above = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
    eye = np.eye(m)
    rows = np.vstack([np.hstack([Gu[below], eye[below]]), np.hstack([Gu[above], -eye[above]])])
    low = np.concatenate([lo[below], np.full(above.size, -np.inf)])
    high = np.concatenate([np.full(below.size, np.inf), hi[above]])
    return rows, low, high


def _with_slacks(
    level: Level,
    N: np.ndarray | None,
    y: np.ndarray,
    H: np.ndarray,
    g: np.ndarray,
    CN: np.ndarray | None,
    lo: np.ndarray | None,
    hi: np.ndarray | None,
    dim: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The level's QP over :math:`(u, w)`: its cost plus :math:`\tfrac12\|w\|^2`, the
    hard rows (no slack) and the level's inequality rows with their slacks."""
    assert level.G is not None and level.lo is not None and level.hi is not None
    m = level.G.shape[0]
    GN = level.G if N is None else level.G @ N
    Gy = level.G @ y
    rows, low, high = _slack_rows(GN, level.lo - Gy, level.hi - Gy)
    Hs = np.zeros((dim + m, dim + m))
    Hs[:dim, :dim] = H
    Hs[dim:, dim:] = (1.0 + _REGULARISATION) * np.eye(m)
    gs = np.concatenate([g, np.zeros(m)])
    if CN is None:
        return Hs, gs, rows, low, high
    assert lo is not None and hi is not None
    hard = np.hstack([CN, np.zeros((CN.shape[0], m))])
    return Hs, gs, np.vstack([hard, rows]), np.concatenate([lo, low]), np.concatenate([hi, high])


def _keep_bounds(
    level: Level,
    y: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The hard inequalities of the levels below: ``C``'s and the level's rows with
    the violation :math:`v` it accepted, :math:`lo - v \le G y \le hi + v`."""
    assert level.G is not None and level.lo is not None and level.hi is not None
    Gy = level.G @ y
    v = bound_violation(Gy, level.lo, level.hi)
    lo, hi = level.lo - v, level.hi + v
    if C is None:
        return level.G, lo, hi
    assert lower is not None and upper is not None
    return np.vstack([C, level.G]), np.concatenate([lower, lo]), np.concatenate([upper, hi])


def _restrict(
    level: Level,
    N: np.ndarray | None,
    y: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    r"""A level in the freedom :math:`y + N u` the levels above left it.

    Returns :math:`M N`, :math:`b - M y`, and the inequalities on :math:`u`:
    :math:`C N` with bounds :math:`\min(l - C y, 0)` and :math:`\max(h - C y, 0)`
    (``None`` for none). ``N=None`` stands for the identity (nothing fixed yet,
    :math:`y = 0`): the level and inequalities are returned as they are.
    """
    if N is None:
        if C is None:
            return level.M, level.b, None, None, None
        return level.M, level.b, C, lower, upper
    dim = N.shape[1]
    MN, r = np.empty((level.b.size, dim)), np.empty(level.b.size)
    low: np.ndarray | None
    high: np.ndarray | None
    if C is None:
        bounds, low, high = np.zeros((0, y.size)), _NO_VALUES, _NO_VALUES
    else:
        bounds, low, high = C, lower, upper
    m = bounds.shape[0]
    CN, lo, hi = np.empty((m, dim)), np.empty(m), np.empty(m)
    restrict_level(level.M, level.b, N, y, bounds, low, high, MN, r, CN, lo, hi)
    if C is None:
        return MN, r, None, None, None
    return MN, r, CN, lo, hi


def _level_cost(
    MN: np.ndarray, r: np.ndarray, damping: float, penalty: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The level's QP cost :math:`\tfrac12 u^T H u + g^T u`, and :math:`G = (MN)^T MN`.

    :math:`H = G + P + (\varepsilon_k + 10^{-12}) I` and :math:`g = -(MN)^T r`, with
    :math:`P` the price the levels above set on their released directions
    (``penalty``, ``None`` for none).
    """
    dim = MN.shape[1]
    G, H, g = np.empty((dim, dim)), np.empty((dim, dim)), np.empty(dim)
    above = _NO_PENALTY if penalty is None else penalty
    level_cost(MN, r, damping + _REGULARISATION, above, G, H, g)
    return G, H, g


def _solve_level(
    backends: Sequence[QPBackend],
    level: int,
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
) -> tuple[np.ndarray, str | None, bool]:
    """The level's QP by its backends in turn: ``(u, fall-back used, solved)``.

    Below level 0, ``u = 0`` is feasible: when no backend solves the level, the
    levels above keep what they achieved and this level gets nothing (``u = 0``,
    ``solved`` false). (An active-set solver may call the sliver of freedom left when
    level 0 ends on a vertex of the bounds infeasible.) At level 0 the
    :class:`SolverError` is raised.
    """
    try:
        u, used = _solve_qp(backends, level, H, g, C, lower, upper)
    except SolverError:
        if level == 0:
            raise
        return np.zeros(g.size), None, False
    return u, used, True


def _hand_down(
    G: np.ndarray,
    MN: np.ndarray,
    sigma0: float,
    sv_tolerance: float,
    N: np.ndarray | None,
    penalty: np.ndarray | None,
    level: int,
) -> tuple[np.ndarray, np.ndarray]:
    r"""The freedom and price a level leaves to the levels below it.

    The task value is kept along the directions the damping let through; the weak
    ones (:math:`\sigma \le \sigma_0`, which the damping suppressed) stay free for the
    levels below, so the damping does not decide task values nobody can then use.
    :math:`\sigma^2` and the right singular vectors come from
    :math:`G = (MN)^T MN` (the thresholds are far above where squaring loses
    precision), or, for a level with fewer rows than free directions, from a QR
    factorisation of :math:`(MN)^T` and the eigensolve of the rows × rows
    :math:`R R^T` (:func:`chester_qp.kernels.hand_down_rows`: the same freedom and
    price, a fraction of the work when the rows are few, as a humanoid's feet among
    its 35 dofs). The levels below pay for what they change of this level's value
    along its weak directions, :math:`\tfrac12 p(\sigma) u^2` with
    :math:`p = \sigma^2/(\sigma_0^2 - \sigma^2)`: nothing where :math:`\sigma = 0`,
    more and more up to the threshold, so a direction passes from this level to the
    ones below smoothly, not all at once (which would make the two take turns, step
    after step, near a singularity).

    Returns the new ``N`` and ``penalty`` (see :func:`chester_qp.kernels.hand_down`);
    ``None`` stands for the identity and for no penalty. Raises :class:`SolverError`
    if ``G`` has no eigensolve (it is not finite).
    """
    basis = _IDENTITY if N is None else N
    price = _NO_PENALTY if penalty is None else penalty
    rows, dim = MN.shape
    try:
        if rows < dim:
            return hand_down_rows(MN, sigma0, sv_tolerance, basis, price)
        return hand_down(G, rows, sigma0, sv_tolerance, basis, price)
    except np.linalg.LinAlgError as error:
        raise _weak_directions_error(level, error) from None


def _weak_directions_error(level: int, error: Exception) -> SolverError:
    return SolverError(
        f"the weak directions of priority level {level} were not found: {error}",
        solver="eigh",
        level=level,
    )


def solve_weighted_rows(
    M: np.ndarray,
    b: np.ndarray,
    row_weights: np.ndarray,
    level_slices: Sequence[slice],
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    backends: Sequence[QPBackend],
    damping: float,
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Sequence[slice]] | None = None,
    curvature: Sequence[tuple[np.ndarray, float]] = (),
    working: WorkingSet | None = None,
) -> HierarchyResult:
    r"""Weighted priorities: one QP over all levels, stacked in ``M`` and ``b``.

    .. math:: \min_y \tfrac12 \|W (M y - b)\|^2 + \tfrac12 \varepsilon \|y\|^2
              \quad\text{s.t.}\quad l \le C y \le h

    with :math:`W` the diagonal of ``row_weights``: with weight :math:`w_k` on every row
    of level :math:`k`, the cost is :math:`\sum_k \tfrac12 w_k^2 \|M_k y - b_k\|^2
    + \tfrac12 \varepsilon \|y\|^2`.

    Parameters
    ----------
    M, b
        Every level's rows and wanted values, highest priority first, one level's
        below the other's.
    row_weights
        The weight of every row of ``M`` (its level's weight, repeated over the
        level's rows).
    level_slices
        The rows of every level in ``M``, for the residuals of the result.
    C, lower, upper
        Hard inequalities ``lower ≤ C y ≤ upper`` (``C=None`` for none).
    backends
        The QP backend, then fall-backs tried in order if it fails.
    damping
        ``ε``.
    bounds
        Every level's inequality rows stacked, ``(G, lo, hi, weights, slices)``:
        ``lo − s ≤ G y ≤ hi + s`` with the cost :math:`\tfrac12 \sum w^2 s^2`, the
        weight of each row's level, and each level's rows in ``G`` (``None`` for none).
    curvature
        The curved tasks, ``(their rows in M, c_t)``: the Hessian is at least ``c_t``
        along the directions the task's weighted rows move weakly (see
        :func:`~.wanted_change.floor_weak_directions`).
    working
        The rows the last step's QP held at a bound, its start for this one
        (:func:`~.active_set.warm_dense_qp`; ``None``: a cold start), updated.

    Returns
    -------
    HierarchyResult
        ``y``, with every level's freedom the full dimension of ``y``.

    Raises
    ------
    SolverError
        If no backend solves the QP.
    """
    ny = M.shape[1]
    H, g = np.empty((ny, ny)), np.empty(ny)
    normal_equations(M, b, row_weights, damping + _REGULARISATION, H, g)
    for rows, c in curvature:
        H = floor_weak_directions(M[rows] * row_weights[rows, None], H, c)
    per_level: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = []
    if bounds is not None and bounds[0].shape[0]:
        G, lo, hi, weights, slices = bounds
        H, g, C, lower, upper = _weighted_slacks(H, g, C, lower, upper, G, lo, hi, weights)
        per_level = [(G[s], lo[s], hi[s]) if s.stop > s.start else None for s in slices]
    start = time.perf_counter()
    z, fallback = _solve_qp(backends, 0, H, g, C, lower, upper, working)
    elapsed = time.perf_counter() - start
    return HierarchyResult(
        z[:ny],
        [ny] * len(level_slices),
        [elapsed],
        fallback,
        [],
        stacked=(M, b, level_slices),
        bounds=per_level,
    )


def _weighted_slacks(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    G: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    weights: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The weighted QP over :math:`(y, s)`: :math:`\tfrac12 \sum w^2 s^2` more in the
    cost, the hard rows (no slack) and :math:`lo - s \le G y \le hi + s`."""
    ny, m = g.size, G.shape[0]
    rows, low, high = _slack_rows(G, lo, hi)
    Hs = np.zeros((ny + m, ny + m))
    Hs[:ny, :ny] = H
    Hs[ny:, ny:] = np.diag(weights * weights + _REGULARISATION)
    gs = np.concatenate([g, np.zeros(m)])
    if C is None:
        return Hs, gs, rows, low, high
    assert lower is not None and upper is not None
    hard = np.hstack([C, np.zeros((C.shape[0], m))])
    return (
        Hs,
        gs,
        np.vstack([hard, rows]),
        np.concatenate([lower, low]),
        np.concatenate([upper, high]),
    )


class CompiledWeighted:
    """The weighted mode's one QP of a stack without inequality rows or curvature
    floors, under hard inequalities kept from step to step, in one compiled call
    (:func:`~chester_qp.control.weighted_kernel.weighted_qp`): the normal equations
    and the compiled dual active-set method, started from the last step's working set,
    as :func:`solve_weighted_rows` takes them one after the other. When that method
    leaves the QP to a backend, the backends solve it as there (:func:`_solve_qp`).

    Parameters
    ----------
    level_slices
        The rows of every level in ``M``, for the residuals of the result.
    unknowns
        The size of ``y``.
    backends
        The QP backend, then fall-backs; the first is exact
        (:attr:`~chester_qp.solvers.QPBackend.exact`).
    damping
        ``ε``.
    """

    def __init__(
        self,
        level_slices: Sequence[slice],
        unknowns: int,
        backends: Sequence[QPBackend],
        damping: float,
    ) -> None:
        self.slices, self.unknowns = list(level_slices), unknowns
        self.backends = list(backends)
        self.damping = float(damping) + _REGULARISATION
        self.working = WorkingSet()

    def solve(
        self,
        M: np.ndarray,
        b: np.ndarray,
        row_weights: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> HierarchyResult:
        """:func:`solve_weighted_rows` of ``M``, ``b`` and ``row_weights`` under
        ``lower ≤ C y ≤ upper``, without inequality rows or curvature floors.

        Raises
        ------
        SolverError
            If no backend solves the QP.
        """
        ny = self.unknowns
        H, g, y = np.empty((ny, ny)), np.empty(ny), np.empty(ny)
        sides = self.working.sides(C.shape[0])
        start = time.perf_counter()
        fallback = None
        if weighted_qp(M, b, row_weights, self.damping, C, lower, upper, sides, H, g, y) < 0:
            y, fallback = _backend_solve(self.backends, 0, H, g, C, lower, upper)
        elapsed = time.perf_counter() - start
        return HierarchyResult(
            y, [ny] * len(self.slices), [elapsed], fallback, [], stacked=(M, b, self.slices)
        )
