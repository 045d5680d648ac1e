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

**Weighted** (:func:`solve_weighted`): one QP with :math:`\sum_k w_k^2 \|M_k y - b_k\|^2`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from ..errors import SolverError
from ..kernels import hand_down, level_cost, normal_equations, restrict_level
from ..solvers import QPBackend

__all__ = ["HierarchyResult", "Level", "solve_cascade", "solve_weighted"]

# Keeps every level's Hessian positive definite when ε = 0 (a backend may refuse a
# semi-definite one); far below any task's scale.
_REGULARISATION = 1e-12

_NO_PENALTY = np.zeros((0, 0))


_IDENTITY = np.zeros((0, 0))  # stands for N = I (nothing fixed yet) in hand_down
_NO_VALUES = np.zeros(0)  # the bounds of a hierarchy without bounds


class Level(NamedTuple):
    """One priority level: rows ``M`` and wanted values ``b`` of ``M y ≈ b``."""

    M: np.ndarray
    b: np.ndarray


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
) -> tuple[np.ndarray, str | None]:
    """Solve with the first backend; on failure try the others in turn."""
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
    damping: Sequence[float],
    sv_tolerance: float = 1e-9,
    singular_threshold: Sequence[float] | None = None,
    level_backends: Sequence[Sequence[QPBackend]] | None = None,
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
    level_backends
        Backends (and fall-backs) of every level, replacing ``backends``: a backend that
        keeps a workspace then keeps one per level.
    singular_threshold
        ``σ₀`` of every level (default ``√ε_k``, where the damping halves a
        direction's gain): directions whose singular value is at or below it are left
        free for lower levels.
    """
    threshold = np.sqrt(damping) if singular_threshold is None else singular_threshold
    ny = levels[0].M.shape[1] if levels else (C.shape[1] if C is not None else 0)
    y = np.zeros(ny)
    N: np.ndarray | None = None  # None stands for the identity (nothing fixed yet)
    unsolved: list[int] = []
    penalty: np.ndarray | None = None  # lower levels' cost of using released directions
    freedom: list[int] = []
    times: list[float] = []
    fallback = None
    for k, level in enumerate(levels):
        dim = ny if N is None else N.shape[1]
        freedom.append(dim)
        if dim == 0:
            times.append(0.0)
            continue
        CN = lo = hi = None
        if N is None:  # nothing fixed yet, y = 0
            MN, r = level.M, level.b
            if C is not None:
                CN, lo, hi = C, lower, upper
        else:
            MN, r = np.empty((level.b.size, dim)), np.empty(level.b.size)
            if C is None:
                bounds, low, high = np.zeros((0, ny)), _NO_VALUES, _NO_VALUES
            else:
                bounds, low, high = C, lower, upper
            m = bounds.shape[0]
            CN, lo, hi = np.empty((m, dim)), np.empty(m), np.empty(m)
            restrict_level(level.M, level.b, N, y, bounds, low, high, MN, r, CN, lo, hi)
            if C is None:
                CN = lo = hi = None
        G, H, g = np.empty((dim, dim)), np.empty((dim, dim)), np.empty(dim)
        above = _NO_PENALTY if penalty is None else penalty
        level_cost(MN, r, damping[k] + _REGULARISATION, above, G, H, g)
        start = time.perf_counter()
        try:
            chosen = backends if level_backends is None else level_backends[k]
            u, used = _solve_qp(chosen, k, H, g, CN, lo, hi)
        except SolverError:
            if k == 0:
                raise
            # Below level 0, u = 0 is feasible: the levels above keep what they
            # achieved and this level gets nothing, which the record says. (An active
            # set solver may call the sliver of freedom left when level 0 ends on a
            # vertex of the bounds infeasible.)
            u, used = np.zeros(dim), None
            unsolved.append(k)
        times.append(time.perf_counter() - start)
        fallback = fallback or used
        y = y + (u if N is None else N @ u)
        if k + 1 < len(levels) and MN.shape[0]:
            # The task value is kept along the directions the damping let through;
            # the weak ones (σ ≤ σ₀, which the damping suppressed) stay free for the
            # levels below, so the damping does not decide task values nobody can
            # then use. σ² and the right singular vectors come from MNᵀMN (the
            # thresholds are far above where squaring loses precision).
            # The levels below pay for what they change of this level's value along
            # its weak directions, ½ p(σ) u² with p = σ²/(σ₀² − σ²): nothing where
            # σ = 0, more and more up to the threshold, so a direction passes from
            # this level to the ones below smoothly, not all at once (which would
            # make the two take turns, step after step, near a singularity).
            try:
                N, penalty = hand_down(
                    G,
                    MN.shape[0],
                    threshold[k],
                    sv_tolerance,
                    _IDENTITY if N is None else N,
                    _NO_PENALTY if penalty is None else penalty,
                )
            except np.linalg.LinAlgError as error:  # no eigensolve of G (not finite)
                raise SolverError(
                    f"the weak directions of priority level {k} were not found: {error}",
                    solver="eigh",
                    level=k,
                ) from None
    # Residuals are those of the final y (lower levels may have moved along directions
    # a level left free), computed when first read.
    return HierarchyResult(y, freedom, times, fallback, unsolved, levels)


def solve_weighted(
    levels: Sequence[Level],
    weights: Sequence[float],
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    backends: Sequence[QPBackend],
    damping: float,
) -> HierarchyResult:
    r"""One QP: :math:`\min \sum_k \tfrac12 w_k^2\|M_k y - b_k\|^2 + \tfrac12\varepsilon\|y\|^2`."""
    sizes = [level.b.size for level in levels]
    ends = np.cumsum(sizes)
    return solve_weighted_rows(
        np.concatenate([level.M for level in levels]),
        np.concatenate([level.b for level in levels]),
        np.repeat(np.asarray(weights, dtype=float), sizes),
        [slice(int(e - n), int(e)) for e, n in zip(ends, sizes)],
        C,
        lower,
        upper,
        backends,
        damping,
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
) -> HierarchyResult:
    """:func:`solve_weighted` on the levels stacked in ``M`` and ``b``, with one weight
    per row (what a controller whose layout does not change passes at every step)."""
    ny = M.shape[1]
    H, g = np.empty((ny, ny)), np.empty(ny)
    normal_equations(M, b, row_weights, damping + _REGULARISATION, H, g)
    start = time.perf_counter()
    y, fallback = _solve_qp(backends, 0, H, g, C, lower, upper)
    elapsed = time.perf_counter() - start
    return HierarchyResult(
        y,
        [ny] * len(level_slices),
        [elapsed],
        fallback,
        [],
        stacked=(M, b, level_slices),
    )
