r"""An exact compiled solver of the small dense QPs of a control step.

.. math:: \min_u \tfrac12 u^T H u + g^T u \quad\text{s.t.}\quad l \le C u \le h

with :math:`H` symmetric positive definite and two-sided rows (a side may be infinite,
:math:`l_i = h_i` makes an equality), without a QP backend's call. Most levels of
most steps are solved by the unconstrained minimiser :math:`u_0 = -H^{-1} g` (one
Cholesky factorisation), accepted as it stands when it meets every row exactly, as
``kernels.free_minimiser`` does; the others by the dual active-set method of Goldfarb
& Idnani (1983), the method DAQP also follows.

**Method.** A working set :math:`W` of rows held at one of their sides
:math:`b_i \in \{l_i, h_i\}`, with signed multipliers :math:`\lambda_i`
(:math:`\lambda_i \ge 0` at an upper side, :math:`\le 0` at a lower one, free for an
equality), and a point that minimises the cost on :math:`C_W u = b_W`:

.. math:: H u + g + C_W^T \lambda_W = 0, \qquad C_W u = b_W .

With :math:`Y = H^{-1} C^T` (one Cholesky solve per row, when the row first enters) and
:math:`S_W = C_W Y_W` (the working rows' Schur complement, factored by Cholesky),
:math:`\lambda_W = S_W^{-1}(C_W u_0 - b_W)` and :math:`u = u_0 - Y_W \lambda_W`.
Starting from :math:`W = \emptyset`, :math:`u = u_0`:

1. Pick the most violated row :math:`p \notin W` (violation over the row's norm); none
   violated by more than :data:`ADD_TOLERANCE`: done. Its side gives the sign
   :math:`s = \pm 1` and the bound :math:`b_p`.
2. Raise its multiplier, :math:`\lambda_p = s\,t`, keeping every working row at its
   bound: :math:`u(t) = u - t d`, :math:`\lambda_W(t) = \lambda_W + t r` with
   :math:`r = -s S_W^{-1} C_W y_p` and :math:`d = s\,y_p + Y_W r`; row :math:`p`
   approaches its bound at the rate :math:`s\,c_p d`, the part of :math:`c_p` that the
   working rows do not span (in :math:`H^{-1}`'s metric).
3. The full step :math:`t_2 = s (c_p u - b_p) / (s\,c_p d)` puts row :math:`p` on its
   bound; the partial step :math:`t_1 = \min_i -\lambda_i / r_i` over the working rows
   whose multiplier would change sign (never an equality row). If :math:`t_2 \le t_1`,
   take it and add :math:`p` to :math:`W`; else take :math:`t_1`, drop the row whose
   multiplier reached 0, and go on raising :math:`\lambda_p` (step 2). A row that the
   working rows span (:math:`s\,c_p d \approx 0`) only moves the multipliers; if none
   can be dropped either, no point meets the rows: the problem is infeasible.

The dual cost never falls, and rises at every step that moves (:math:`t > 0`), so no
working set comes back after such a step and the method ends after a few passes over
the rows; a cap on the steps (:func:`dense_qp`) bounds the degenerate cases (ties at
:math:`t = 0`). At the end :math:`\lambda_W` and :math:`u` are solved once more from
:math:`W` (not the running updates) and refined on the working rows
(:data:`REFINEMENTS` solves of :math:`S_W \delta = C_W u - b_W`, moving :math:`u` by
:math:`-Y_W \delta`: with an ill-conditioned :math:`H`, :math:`u` is a small difference
of large vectors and misses its bounds by :math:`\sim\operatorname{cond}(H)` ulps
before). The answer is accepted only if it meets the **KKT conditions**, checked
here (:func:`kkt_holds`): every row within :data:`FEASIBILITY_TOLERANCE` of its bounds,
a positive multiplier only at an upper side and a negative one only at a lower side
(sign and complementarity), and :math:`Hu + g + C^T\lambda = 0` to
:data:`STATIONARITY_TOLERANCE`. :math:`H \succ 0` makes that point the QP's unique
minimiser: any exact backend's answer, up to round-off. Anything else (``H`` not
positive definite, non-finite input, an infeasible problem, the cap, working rows that
are nearly dependent, the check failing) is reported as a failure, for the caller to ask
a QP backend.

Tolerances are relative to the scale of what they compare: a row's
:math:`s_i = \max(1, |b_i|, \sum_j |C_{ij} u_j|)`; for stationarity, the largest
:math:`\sigma = \max_j \big(\sum_k |H_{jk} u_k| + |g_j| + \sum_i |C_{ij} \lambda_i|\big)`
(a norm-wise test: a component whose own terms are tiny carries the round-off of the
others, since :math:`u = u_0 - Y_W \lambda_W` is a difference of larger vectors).

Reference: D. Goldfarb and A. Idnani, "A numerically stable dual method for solving
strictly convex quadratic programs", Mathematical Programming 27 (1983).
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from ..kernels import cholesky, cholesky_solve, row_space_factor, row_space_times

__all__ = [
    "ADD_TOLERANCE",
    "DEGENERATE",
    "DEPENDENCE_TOLERANCE",
    "FEASIBILITY_TOLERANCE",
    "INFEASIBLE",
    "ITERATION_CAP",
    "KKT_UNMET",
    "NOT_CONVEX",
    "NOT_FINITE",
    "REFINEMENTS",
    "SIGN_TOLERANCE",
    "STATIONARITY_TOLERANCE",
    "WorkingSet",
    "dense_qp",
    "holds_any",
    "kkt_holds",
    "kkt_holds_rows",
    "row_space_guess",
    "row_space_qp",
    "solve_dense_qp",
    "warm_dense_qp",
]

#: A row violated by more than this (relative to its scale) joins the working set:
#: far below any backend's tolerance, above the round-off of a row held at its bound.
ADD_TOLERANCE = 1e-12
#: How far (relative) an accepted answer may lie outside a row's bounds; DAQP's
#: ``primal_tol`` as chester_qp sets it.
FEASIBILITY_TOLERANCE = 1e-10
#: How far (relative) an accepted answer's gradient of the Lagrangian may be from 0.
STATIONARITY_TOLERANCE = 1e-10
#: A multiplier whose force :math:`|\lambda_i| \|c_i\|_\infty` is below this fraction
#: of the largest force (of :math:`g` and of every row) counts as 0 in the sign check.
SIGN_TOLERANCE = 1e-10
#: A row whose remaining part :math:`s\,c_p d` is below this fraction of
#: :math:`c_p H^{-1} c_p^T` is taken as spanned by the working rows.
DEPENDENCE_TOLERANCE = 1e-12

#: Refinement steps of the final point on the working rows (see dense_qp's end).
REFINEMENTS = 2

# Failures: a negative status of dense_qp (a success is the number of steps taken).
#: ``H`` is not positive definite (its Cholesky factorisation failed).
NOT_CONVEX = -1
#: An input or an iterate is not finite.
NOT_FINITE = -2
#: No point meets the rows (a row with ``l > h``, or a violated row the working rows
#: span with no multiplier to drop).
INFEASIBLE = -3
#: The cap on the steps was reached.
ITERATION_CAP = -4
#: The working rows' Schur complement is not numerically positive definite.
DEGENERATE = -5
#: The answer did not pass the KKT check.
KKT_UNMET = -6


@kernel
def _row_value(C, i, u):
    """``C[i] @ u`` and ``Σ_j |C[i, j] u[j]|`` (the scale of its round-off), in four
    interleaved partial sums (a single running sum waits on each addition)."""
    n = u.size
    v0 = v1 = v2 = v3 = 0.0
    s0 = s1 = s2 = s3 = 0.0
    end = n - n % 4
    for j in range(0, end, 4):
        t0 = C[i, j] * u[j]
        t1 = C[i, j + 1] * u[j + 1]
        t2 = C[i, j + 2] * u[j + 2]
        t3 = C[i, j + 3] * u[j + 3]
        v0 += t0
        v1 += t1
        v2 += t2
        v3 += t3
        s0 += abs(t0)
        s1 += abs(t1)
        s2 += abs(t2)
        s3 += abs(t3)
    for j in range(end, n):
        t0 = C[i, j] * u[j]
        v0 += t0
        s0 += abs(t0)
    return (v0 + v1) + (v2 + v3), (s0 + s1) + (s2 + s3)


@kernel
def _row_scale(size, bound):
    """The scale of a row's tolerances: ``max(1, |bound|, size)`` (an infinite bound
    is never compared, so it does not count)."""
    scale = max(1.0, size)
    if np.isfinite(bound):
        scale = max(scale, abs(bound))
    return scale


@kernel
def _dot(a, b):
    """``a @ b``, in four interleaved partial sums."""
    n = a.size
    s0 = s1 = s2 = s3 = 0.0
    end = n - n % 4
    for j in range(0, end, 4):
        s0 += a[j] * b[j]
        s1 += a[j + 1] * b[j + 1]
        s2 += a[j + 2] * b[j + 2]
        s3 += a[j + 3] * b[j + 3]
    for j in range(end, n):
        s0 += a[j] * b[j]
    return (s0 + s1) + (s2 + s3)


@kernel
def _working_factor(C, Y, work, k):
    """The lower Cholesky factor of :math:`S_W = C_W H^{-1} C_W^T`, ``(k, k)``, and
    whether it exists."""
    S = np.empty((k, k))
    for a in range(k):
        for b in range(a + 1):
            S[a, b] = _dot(C[work[a]], Y[work[b]])
    LS = np.empty((k, k))
    return LS, cholesky(S, 0.0, LS)


@kernel
def kkt_holds(H, g, C, lower, upper, u, multipliers):
    r"""Whether ``u`` and the signed ``multipliers`` (one per row of ``C``) meet the
    KKT conditions of :math:`\min \tfrac12 u^T H u + g^T u` s.t. :math:`l \le C u \le h`
    to this module's tolerances (relative to the scales stated in the module's
    docstring):

    - :math:`l_i - \tau s_i \le c_i u \le h_i + \tau s_i` (:data:`FEASIBILITY_TOLERANCE`);
    - :math:`\lambda_i > 0` only where :math:`|c_i u - h_i| \le \tau s_i`,
      :math:`\lambda_i < 0` only where :math:`|c_i u - l_i| \le \tau s_i` (sign and
      complementarity; a multiplier whose force :math:`|\lambda_i| \|c_i\|_\infty` is
      below :data:`SIGN_TOLERANCE` of the largest force, of :math:`g` or of a row,
      counts as 0);
    - :math:`\|H u + g + C^T \lambda\|_\infty \le \tau_s \sigma`
      (:data:`STATIONARITY_TOLERANCE`);
    - everything finite.
    """
    n = g.size
    residual = np.empty(n)
    scale = np.empty(n)
    for j in range(n):
        value, size = _row_value(H, j, u)
        residual[j] = g[j] + value
        scale[j] = abs(g[j]) + size
    return _kkt_of_gradient(g, residual, scale, C, lower, upper, u, multipliers)


@kernel
def kkt_holds_rows(MN, r, damping, C, lower, upper, u, multipliers):
    r""":func:`kkt_holds` for a priority level's cost without a price from above,
    :math:`H = (MN)^T MN + \varepsilon I`, :math:`g = -(MN)^T r`, from ``MN`` (fewer
    rows than unknowns) without forming :math:`H`: the cost's gradient is
    :math:`H u + g = (MN)^T (MN\,u - r) + \varepsilon u`, and its scale, in place of
    :math:`\sum_k |H_{jk} u_k|`, the bound of it
    :math:`\sum_p |MN_{pj}| \sum_k |MN_{pk} u_k| + \varepsilon |u_j|` (a row-space
    answer is a working set's exact minimiser: its gradient is round-off, well inside
    either scale's tolerance)."""
    rows, n = MN.shape
    products = np.empty(rows)
    sizes = np.empty(rows)
    for p in range(rows):
        products[p], sizes[p] = _row_value(MN, p, u)
    g = np.empty(n)
    residual = np.empty(n)
    scale = np.empty(n)
    for j in range(n):
        gj = value = size = 0.0
        for p in range(rows):
            a = MN[p, j]
            gj -= a * r[p]
            value += a * products[p]
            size += abs(a) * sizes[p]
        g[j] = gj
        residual[j] = gj + value + damping * u[j]
        scale[j] = abs(gj) + size + damping * abs(u[j])
    return _kkt_of_gradient(g, residual, scale, C, lower, upper, u, multipliers)


@kernel
def _kkt_of_gradient(g, residual, scale, C, lower, upper, u, multipliers):
    """:func:`kkt_holds` given the cost's gradient at ``u``, ``residual`` (:math:`Hu +
    g`, then the rows' forces added in place) and its ``scale``."""
    n = g.size
    m = C.shape[0]
    force = 0.0
    for j in range(n):
        if not (np.isfinite(u[j]) and np.isfinite(g[j])):
            return False
        force = max(force, abs(g[j]))
    values = np.empty(m)
    sizes = np.empty(m)
    forces = np.zeros(m)
    for i in range(m):
        value, size = _row_value(C, i, u)
        if not (np.isfinite(value) and np.isfinite(multipliers[i])):
            return False
        values[i] = value
        sizes[i] = size
        if not (
            lower[i] - FEASIBILITY_TOLERANCE * _row_scale(size, lower[i])
            <= value
            <= upper[i] + FEASIBILITY_TOLERANCE * _row_scale(size, upper[i])
        ):
            return False
        lam = multipliers[i]
        if lam == 0.0:
            continue
        largest = 0.0
        for j in range(n):
            term = C[i, j] * lam
            residual[j] += term
            scale[j] += abs(term)
            largest = max(largest, abs(C[i, j]))
        forces[i] = abs(lam) * largest
        force = max(force, forces[i])
    largest_residual = 0.0
    largest_scale = 0.0
    for j in range(n):
        largest_residual = max(largest_residual, abs(residual[j]))
        largest_scale = max(largest_scale, scale[j])
    if not largest_residual <= STATIONARITY_TOLERANCE * largest_scale:
        return False
    for i in range(m):
        if forces[i] <= SIGN_TOLERANCE * force:
            continue
        size = sizes[i]
        if multipliers[i] > 0.0:
            if not abs(values[i] - upper[i]) <= FEASIBILITY_TOLERANCE * _row_scale(size, upper[i]):
                return False
        elif not abs(values[i] - lower[i]) <= FEASIBILITY_TOLERANCE * _row_scale(size, lower[i]):
            return False
    return True


@kernel
def dense_qp(H, g, C, lower, upper, max_iterations, u, multipliers):
    r"""The minimiser of :math:`\tfrac12 u^T H u + g^T u` s.t. :math:`l \le C u \le h`
    by the dual active-set method (the module's docstring), into ``u``, with the
    signed multipliers of the rows into ``multipliers`` (:math:`Hu + g + C^T\lambda =
    0`; positive at an upper side, negative at a lower one, 0 off the working set).

    Parameters
    ----------
    H, g
        The cost, ``(n, n)`` symmetric positive definite and ``(n,)``.
    C, lower, upper
        The rows, ``(m, n)``, and their sides, ``(m,)`` (``∓inf`` for none).
    max_iterations
        Cap on the steps (one per row added or dropped); 0 or less:
        :math:`3 (n + m) + 10`.
    u, multipliers
        Outputs, ``(n,)`` and ``(m,)`` (or a ``(0,)`` array when the multipliers are
        not wanted); undefined after a failure.

    Returns
    -------
    int
        The number of steps taken (≥ 0) when the answer passed :func:`kkt_holds`, else
        a failure: :data:`NOT_CONVEX`, :data:`NOT_FINITE`, :data:`INFEASIBLE`,
        :data:`ITERATION_CAP`, :data:`DEGENERATE` or :data:`KKT_UNMET`.
    """
    return warm_dense_qp(H, g, C, lower, upper, max_iterations, u, multipliers, np.zeros(0))


@kernel
def warm_dense_qp(H, g, C, lower, upper, max_iterations, u, multipliers, working):
    r""":func:`dense_qp` started from a guess of the working set, ``working``: the
    side every row was held at (``+1`` upper, ``-1`` lower, ``0`` free) in the last
    answer of a QP with the same rows (a control step's previous one, where the same
    joint stays on its limit step after step), overwritten with this answer's (all 0
    after a failure, or when the free minimiser meets every row). A ``working`` of
    another size than ``C``'s rows (``(0,)``) starts from the empty set.

    The guess is taken as far as it is a valid start of the method (the module's
    docstring): its rows' :math:`Y` and :math:`S_W` are formed and
    :math:`\lambda_W = S_W^{-1}(C_W u_0 - b_W)` solved; a row whose multiplier has the
    wrong sign for its side is dropped and the rest solved again, until every sign is
    right (or nothing is left). Then :math:`u = u_0 - Y_W \lambda_W` minimises the
    cost on the kept rows with dual-feasible multipliers, which is what the method
    keeps at every step, and it goes on from there: most steps then find no row
    violated and end at once. Rows that the working set no longer needs are dropped on
    the way, as in a cold start; the answer is the same unique minimiser, and it is
    accepted only after the same KKT check. Arguments and return as :func:`dense_qp`.
    """
    status = _solve_from(H, g, C, lower, upper, max_iterations, u, multipliers, working)
    if status < 0 and working.size == C.shape[0]:
        for i in range(working.size):
            working[i] = 0.0
    return status


@kernel
def row_space_qp(MN, r, damping, H, g, C, lower, upper, u, multipliers, working):
    r""":func:`warm_dense_qp` of a priority level's QP whose cost has no price from
    above, :math:`H = (MN)^T MN + \varepsilon I`, :math:`g = -(MN)^T r`
    (``MN`` of fewer rows than unknowns, :math:`\varepsilon > 0`), with the guess
    ``working`` tried first in the level's row space.

    With :math:`K = MN\,(MN)^T + \varepsilon I` (``rows × rows``), the Woodbury
    identity gives :math:`H^{-1} = \varepsilon^{-1} (I - (MN)^T K^{-1} MN)`, so the
    method's pieces for the guess's rows :math:`W` (the module's docstring) need no
    ``dim × dim`` factorisation: :math:`u_0 = (MN)^T K^{-1} r`,
    :math:`Y_W^T = H^{-1} C_W^T = \varepsilon^{-1} (C_W^T - (MN)^T K^{-1} MN\,C_W^T)`,
    then :math:`S_W = C_W Y_W^T`, :math:`\lambda_W = S_W^{-1}(C_W u_0 - b_W)`,
    :math:`u = u_0 - Y_W^T \lambda_W` and the same refinements as the method's end.
    (A direction :math:`H^{-1}` stretches, by :math:`1/\varepsilon`, carries the
    same :math:`\operatorname{cond}(H)` ulps of round-off as a Cholesky solve with
    :math:`H` does.) The point is accepted only if it passes the KKT check
    (:func:`kkt_holds_rows`, from ``MN``: :func:`row_space_guess`): then it is the
    QP's unique minimiser, and ``working`` stays as it is. Otherwise (an empty guess,
    a wrong one: a joint left its limit or another reached one)
    :func:`warm_dense_qp` runs from the guess as it would without this step.
    Arguments and return as :func:`warm_dense_qp` (``max_iterations``: its default)."""
    if row_space_guess(MN, r, damping, C, lower, upper, u, multipliers, working):
        return 0
    return warm_dense_qp(H, g, C, lower, upper, 0, u, multipliers, working)


@kernel
def row_space_guess(MN, r, damping, C, lower, upper, u, multipliers, working):
    """Whether :func:`row_space_qp`'s point from the guess ``working`` (which holds a
    row) is the level's QP's answer, into ``u`` and ``multipliers``: it passes
    :func:`kkt_holds_rows`, which needs no ``dim × dim`` cost (a level's held bounds
    held again, the common step, forms none). ``working`` is left as it is."""
    m = C.shape[0]
    if working.size != m or not damping > 0.0 or not holds_any(working):
        return False
    lam = np.empty(m)
    if not _row_space_held(MN, r, damping, C, lower, upper, working, u, lam):
        return False
    if not kkt_holds_rows(MN, r, damping, C, lower, upper, u, lam):
        return False
    for i in range(multipliers.size):
        multipliers[i] = lam[i]
    return True


@kernel
def _row_space_held(MN, r, damping, C, lower, upper, working, u, lam):
    """:func:`row_space_qp`'s point from the guess ``working``, into ``u`` and
    ``lam``; ``False`` when the guess holds a row at an infinite side, more rows than
    unknowns, or rows whose Schur complement is not positive definite."""
    rows, n = MN.shape
    m = C.shape[0]
    work = np.empty(n, dtype=np.int64)
    side = np.zeros(m)
    k = 0
    for i in range(m):
        s = working[i]
        if s == 0.0:
            continue
        bound = upper[i] if s > 0.0 else lower[i]
        if k == n or not np.isfinite(bound):
            return False
        work[k] = i
        side[i] = 1.0 if s > 0.0 else -1.0
        k += 1
    L = np.empty((rows, rows))
    if not row_space_factor(MN, damping, L):
        return False
    u0 = np.empty(n)
    row_space_times(MN, L, r, u0)
    Y = np.empty((m, n))  # row i: H⁻¹ c_iᵀ, for the guess's rows only
    t = np.empty(rows)
    for a in range(k):
        i = work[a]
        for p in range(rows):
            t[p] = _dot(MN[p], C[i])
        row_space_times(MN, L, t, Y[i])
        for j in range(n):
            Y[i, j] = (C[i, j] - Y[i, j]) / damping
    if _working_set_answer(C, lower, upper, u0, Y, work, side, lam, k, u) < 0:
        return False
    for j in range(n):
        if not np.isfinite(u[j]):
            return False
    return True


@kernel
def _solve_from(H, g, C, lower, upper, max_iterations, u, multipliers, working):
    """:func:`warm_dense_qp`'s work; ``working`` is written on success only."""
    n = g.size
    m = C.shape[0]
    warm = working.size == m
    if warm and holds_any(working):
        # The last answer's joints on their limits, tried before anything else.
        lam = np.empty(m)
        if _held_boxes(H, g, C, lower, upper, working, u, lam):
            for i in range(multipliers.size):
                multipliers[i] = lam[i]
            return 0
    L = np.empty((n, n))
    start = _free_start(H, g, C, lower, upper, L, u)
    if start <= 0:  # the free minimiser meets every row (0), or a failure
        for i in range(multipliers.size):
            multipliers[i] = 0.0
        if warm:
            for i in range(m):
                working[i] = 0.0
        return start
    u0 = u.copy()
    norms = np.full(m, -1.0)  # a row's norm, once the row is violated
    cap = max_iterations if max_iterations > 0 else 3 * (n + m) + 10
    Y = np.empty((m, n))  # row i: H⁻¹ c_iᵀ, once row i has been picked
    has_y = np.zeros(m, dtype=np.bool_)
    work = np.empty(n, dtype=np.int64)  # the working rows (independent: at most n)
    side = np.zeros(m)  # +1 held at its upper side, -1 at its lower side
    lam = np.zeros(m)
    in_work = np.zeros(m, dtype=np.bool_)
    k = 0
    if warm and holds_any(working):
        k = _warm_start(C, lower, upper, L, u0, Y, has_y, work, side, lam, in_work, working, u)
    steps = 0
    while True:
        p, sign = _most_violated(C, lower, upper, u, in_work, norms)
        if p == NOT_FINITE:
            return NOT_FINITE
        if p < 0:
            break
        if not has_y[p]:
            cholesky_solve(L, C[p], Y[p])
            has_y[p] = True
        k, steps = _raise_multiplier(
            C, lower, upper, u, Y, work, side, lam, in_work, k, steps, cap, p, sign
        )
        if k < 0:  # a failure's code
            return k
    status = _working_set_answer(C, lower, upper, u0, Y, work, side, lam, k, u)
    if status < 0:
        return status
    for i in range(multipliers.size):
        multipliers[i] = lam[i]
    if not kkt_holds(H, g, C, lower, upper, u, lam):
        return KKT_UNMET
    if warm:
        for i in range(m):
            working[i] = 0.0
        for a in range(k):
            working[work[a]] = side[work[a]]
    return steps


@kernel
def holds_any(working):
    """Whether a guess of the working set holds a row (most steps' guess is empty:
    nothing to set up for it)."""
    for i in range(working.size):
        if working[i] != 0.0:
            return True
    return False


@kernel
def _held_boxes(H, g, C, lower, upper, working, u, lam):
    r"""The QP's answer guessed from ``working`` when every row it holds is a box
    (one non-zero, :math:`c_i u_j = b_i`, each on its own unknown: a joint limit),
    into ``u`` and ``lam``, and whether it passed :func:`kkt_holds`.

    With the unknowns :math:`X` those rows fix, :math:`u_X = b / c`, the rest solve
    the cost's stationarity on their own, :math:`H_{FF} u_F = -(g_F + H_{FX} u_X)`
    (one Cholesky factorisation of the free block, no :math:`H^{-1}` rows), and each
    held row's multiplier is what its unknown's stationarity leaves,
    :math:`\lambda_i = -(H u + g)_j / c_i`. If the guess is right (the same joints on
    the same limits as last step), that point meets the KKT conditions and is the
    QP's unique minimiser; if not, ``False``, and the method runs as without it."""
    n, m = g.size, C.shape[0]
    fixed = np.zeros(n, dtype=np.bool_)
    column = np.full(m, -1)
    held = 0
    for i in range(m):
        lam[i] = 0.0
        if working[i] == 0.0:
            continue
        j = -1
        for c in range(n):
            if C[i, c] != 0.0:
                if j >= 0:
                    return False  # not a box
                j = c
        bound = upper[i] if working[i] > 0.0 else lower[i]
        if j < 0 or fixed[j] or not np.isfinite(bound):
            return False
        fixed[j] = True
        column[i] = j
        u[j] = bound / C[i, j]
        held += 1
    if held == 0:
        return False
    free = np.empty(n - held, dtype=np.int64)
    f = 0
    for j in range(n):
        if not fixed[j]:
            free[f] = j
            f += 1
    HFF = np.empty((f, f))
    rhs = np.empty(f)
    for a in range(f):
        i = free[a]
        s = -g[i]
        for j in range(n):
            if fixed[j]:
                s -= H[i, j] * u[j]
        rhs[a] = s
        for c in range(a + 1):
            HFF[a, c] = H[i, free[c]]
    L = np.empty((f, f))
    if not cholesky(HFF, 0.0, L):
        return False
    x = np.empty(f)
    cholesky_solve(L, rhs, x)
    for a in range(f):
        u[free[a]] = x[a]
    for i in range(m):
        j = column[i]
        if j >= 0:
            lam[i] = -(_row_value(H, j, u)[0] + g[j]) / C[i, j]
    return kkt_holds(H, g, C, lower, upper, u, lam)


@kernel
def _warm_start(C, lower, upper, L, u0, Y, has_y, work, side, lam, in_work, working, u):
    r"""The start of :func:`warm_dense_qp` from the guess ``working``: the rows it
    holds at a finite side (at most ``n``), less those whose multiplier
    :math:`\lambda_W = S_W^{-1}(C_W u_0 - b_W)` has the wrong sign, into the working
    set (``work``, ``side``, ``in_work``, ``lam``) and :math:`u = u_0 - Y_W \lambda_W`
    into ``u``. Returns the number of rows kept (0, with ``u`` left at :math:`u_0`,
    when their Schur complement is not positive definite)."""
    n = u0.size
    k = 0
    for i in range(C.shape[0]):
        s = working[i]
        if s == 0.0 or k == n:
            continue
        bound = upper[i] if s > 0.0 else lower[i]
        if not np.isfinite(bound):
            continue
        work[k] = i
        side[i] = 1.0 if s > 0.0 else -1.0
        k += 1
    if k == 0:
        return 0
    for a in range(k):
        i = work[a]
        cholesky_solve(L, C[i], Y[i])
        has_y[i] = True
    r = np.empty(k)
    miss = np.empty(k)
    while k > 0:
        LS, ok = _working_factor(C, Y, work, k)
        if not ok:
            return 0
        _working_misses(C, lower, upper, side, work, k, u0, miss)
        cholesky_solve(LS, miss[:k], r[:k])
        kept = 0
        for a in range(k):
            i = work[a]
            # An equality keeps any sign; a side's multiplier must push u onto it.
            if lower[i] == upper[i] or side[i] * r[a] >= 0.0:
                work[kept] = i
                r[kept] = r[a]
                kept += 1
        if kept == k:
            break
        k = kept
    for a in range(k):
        lam[work[a]] = r[a]
        in_work[work[a]] = True
    for j in range(n):
        uj = u0[j]
        for a in range(k):
            uj -= r[a] * Y[work[a], j]
        u[j] = uj
    return k


@kernel
def _free_start(H, g, C, lower, upper, L, u):
    """The start: ``H``'s Cholesky factor into ``L`` and the free minimiser
    :math:`u_0 = -H^{-1} g` into ``u``. Returns 0 when :math:`u_0` meets every row
    (the QP's minimiser as it stands: ``kernels.free_minimiser``'s rule), 1 when the
    method must go on, or a failure (``H`` not positive definite, a non-finite
    :math:`u_0` or bound, bounds no point meets)."""
    n, m = g.size, C.shape[0]
    if not cholesky(H, 0.0, L):
        return NOT_CONVEX
    cholesky_solve(L, -g, u)
    for j in range(n):
        if not np.isfinite(u[j]):
            return NOT_FINITE
    met = True
    for i in range(m):
        if not (lower[i] <= _row_value(C, i, u)[0] <= upper[i]):  # (no row views)
            met = False
            break
    if met:
        return 0
    # Bounds no point meets (a NaN one meets none either, so none reached the return).
    for i in range(m):
        if np.isnan(lower[i]) or np.isnan(upper[i]):
            return NOT_FINITE
        if lower[i] > upper[i] or lower[i] == np.inf or upper[i] == -np.inf:
            return INFEASIBLE
    return 1


@kernel
def _most_violated(C, lower, upper, u, in_work, norms):
    """Step 1: the row off the working set that ``u`` violates most (by more than
    :data:`ADD_TOLERANCE` of its scale; violation over the row's norm, kept in
    ``norms`` once computed) and its side, ``(p, ±1)``; ``(-1, 0)`` for none,
    ``(NOT_FINITE, 0)`` for a non-finite row value."""
    p = -1
    sign = 0.0
    worst = 0.0
    for i in range(C.shape[0]):
        if in_work[i]:
            continue
        value, size = _row_value(C, i, u)
        if not np.isfinite(size):
            return NOT_FINITE, 0.0
        if lower[i] <= value <= upper[i]:
            continue
        if value > upper[i] + ADD_TOLERANCE * _row_scale(size, upper[i]):
            excess, direction = value - upper[i], 1.0
        elif value < lower[i] - ADD_TOLERANCE * _row_scale(size, lower[i]):
            excess, direction = lower[i] - value, -1.0
        else:
            continue
        if norms[i] < 0.0:
            norms[i] = max(np.sqrt(_dot(C[i], C[i])), 1e-300)
        if excess / norms[i] > worst:
            p, sign, worst = i, direction, excess / norms[i]
    return p, sign


@kernel
def _raise_multiplier(C, lower, upper, u, Y, work, side, lam, in_work, k, steps, cap, p, sign):
    """Steps 2–3: raise row ``p``'s multiplier (side ``sign``) until it reaches its
    bound, dropping on the way the working rows whose multiplier reaches 0; ``u``,
    ``lam`` and the working set (``work[:k]``, ``side``, ``in_work``) in place.
    Returns ``(k, steps)`` after it, or ``(failure, steps)``."""
    n = u.size
    r = np.empty(n)
    d = np.empty(n)
    s_p = np.empty(n)
    bound = upper[p] if sign > 0.0 else lower[p]
    own = _dot(C[p], Y[p])  # c_p H⁻¹ c_pᵀ
    while True:
        steps += 1
        if steps > cap:
            return ITERATION_CAP, steps
        if k > 0:
            LS, ok = _working_factor(C, Y, work, k)
            if not ok:
                return DEGENERATE, steps
            for a in range(k):
                s_p[a] = _dot(C[work[a]], Y[p])
            cholesky_solve(LS, s_p[:k], r[:k])
        for a in range(k):
            r[a] *= -sign
        for j in range(n):
            dj = sign * Y[p, j]
            for a in range(k):
                dj += r[a] * Y[work[a], j]
            d[j] = dj
        rate = sign * _dot(C[p], d)  # s c_p d ≥ 0
        dependent = k == n or not rate > DEPENDENCE_TOLERANCE * own
        t1 = np.inf
        drop = -1
        for a in range(k):
            i = work[a]
            if lower[i] == upper[i]:  # an equality keeps any sign
                continue
            change = side[i] * r[a]
            if change < 0.0:
                ratio = max(side[i] * lam[i], 0.0) / -change
                if ratio < t1:
                    t1, drop = ratio, a
        if dependent:
            if drop < 0:
                return INFEASIBLE, steps
            t2 = np.inf
        else:
            t2 = max(sign * (_dot(C[p], u) - bound), 0.0) / rate
        t = min(t1, t2)
        if not np.isfinite(t):
            return NOT_FINITE, steps
        if not dependent:
            for j in range(n):
                u[j] -= t * d[j]
        for a in range(k):
            lam[work[a]] += t * r[a]
        lam[p] += sign * t
        if t2 <= t1:
            work[k] = p
            side[p] = sign
            in_work[p] = True
            return k + 1, steps
        i = work[drop]
        lam[i] = 0.0
        in_work[i] = False
        for a in range(drop, k - 1):
            work[a] = work[a + 1]
        k -= 1


@kernel
def _working_misses(C, lower, upper, side, work, k, u, out):
    """How far ``u`` misses each working row's bound, :math:`C_W u - b_W`, into
    ``out[:k]``."""
    for a in range(k):
        i = work[a]
        bound = upper[i] if side[i] > 0.0 else lower[i]
        out[a] = _dot(C[i], u) - bound


@kernel
def _working_set_answer(C, lower, upper, u0, Y, work, side, lam, k, u):
    r"""The answer from the working set itself, not from the running updates:
    :math:`\lambda_W = S_W^{-1}(C_W u_0 - b_W)`, :math:`u = u_0 - Y_W \lambda_W`,
    then :data:`REFINEMENTS` refinements on the working rows; into ``u`` and ``lam``.
    Returns 0, or :data:`DEGENERATE` for nearly dependent working rows."""
    n = u.size
    for i in range(lam.size):
        lam[i] = 0.0
    if k == 0:
        return 0
    r = np.empty(n)
    s_p = np.empty(n)
    LS, ok = _working_factor(C, Y, work, k)
    if not ok:
        return DEGENERATE
    _working_misses(C, lower, upper, side, work, k, u0, s_p)
    cholesky_solve(LS, s_p[:k], r[:k])
    for j in range(n):
        uj = u0[j]
        for a in range(k):
            uj -= r[a] * Y[work[a], j]
        u[j] = uj
    for a in range(k):
        lam[work[a]] = r[a]
    # With an ill-conditioned H, u0 and Y_W λ_W are large and u their small
    # difference: the working rows miss their bounds by ~ cond(H) ulps. Solving
    # S_W δ = C_W u - b_W and moving along Y_W δ (a step that keeps u of the form
    # u0 - Y_W λ) removes that miss; the correction is small, so its own round-off is.
    for _ in range(REFINEMENTS):
        _working_misses(C, lower, upper, side, work, k, u, s_p)
        cholesky_solve(LS, s_p[:k], r[:k])
        for j in range(n):
            for a in range(k):
                u[j] -= r[a] * Y[work[a], j]
        for a in range(k):
            lam[work[a]] += r[a]
    return 0


def solve_dense_qp(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray | None,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    max_iterations: int = 0,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The QP's minimiser and its rows' multipliers by :func:`dense_qp`, or ``None``
    when it reports a failure.

    Parameters
    ----------
    H, g
        The cost, ``(n, n)`` symmetric positive definite and ``(n,)``, float64.
    C, lower, upper
        The rows ``(m, n)`` and their sides ``(m,)``, float64 (``None`` for none).
    max_iterations
        Cap on the steps; 0: :func:`dense_qp`'s default.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray) or None
        ``u`` ``(n,)`` and the signed multipliers ``(m,)``.
    """
    if C is None or lower is None or upper is None:
        C, lower, upper = np.zeros((0, g.size)), np.zeros(0), np.zeros(0)
    u, multipliers = np.empty(g.size), np.empty(C.shape[0])
    if dense_qp(H, g, C, lower, upper, max_iterations, u, multipliers) < 0:
        return None
    return u, multipliers


class WorkingSet:
    """The sides a QP's rows were held at in its last answer (``+1`` upper, ``-1``
    lower, ``0`` free), kept from one control step to the next for
    :func:`warm_dense_qp`: a QP whose rows keep their meaning from step to step (the
    joint limits) starts from them."""

    def __init__(self) -> None:
        self._sides = np.zeros(0)

    def sides(self, rows: int) -> np.ndarray:
        """The kept sides of a QP with ``rows`` rows (all 0, a cold start, when the
        last QP had another number of rows), for :func:`warm_dense_qp` to update."""
        if self._sides.size != rows:
            self._sides = np.zeros(rows)
        return self._sides
