r"""Compiled kernels of the control step's hot path.

A control step on a small robot is a few hundred floating-point operations spread
over dozens of array operations; called one by one from Python, each costs far more
to dispatch than to compute. These kernels fuse the fixed parts of a step that every
stack shares (the reduction to the free unknowns, the bounds, the levels' QP costs,
the weighted normal equations, the report's pseudoinverse) into single compiled
calls, compiled with numba on first use and cached on disk. Kernels of one task type
or of the frame kinematics live in that type's module (``chester_qp.tasks.point``,
``chester_qp.model.frames``).

Most kernels write into arrays their caller gives (new ones at every step where a
step's record keeps them), all read MuJoCo's ``MjData`` arrays as they are, and each
has a NumPy statement of what it computes in its docstring; the tests check each one
against that statement. Inputs reach them already checked (float64 arrays, floats):
the tasks and constraints check what they are given when it is set.
"""

from __future__ import annotations

import numpy as np

from .jit import kernel

__all__ = [
    "all_within",
    "box_bounds",
    "box_columns",
    "cholesky",
    "cholesky_solve",
    "clamp_bounds",
    "coupled_change",
    "damped_pseudoinverse_step",
    "finish_step",
    "free_minimiser",
    "hand_down",
    "hand_down_rows",
    "integrate_and_couple",
    "level_cost",
    "meets_rows",
    "normal_equations",
    "prescribe",
    "reduce_rows",
    "restore_and_clip",
    "restrict_boxed_level",
    "restrict_level",
    "row_space_factor",
    "row_space_minimiser",
    "row_space_times",
    "rows_squares_finite",
    "squares_finite",
    "step_change",
    "used_columns",
]


@kernel
def _cholesky(G, shift, L):
    r"""The lower Cholesky factor of :math:`G - \text{shift}\,I` (read from ``G``'s
    lower triangle) into ``L``'s lower triangle, and its transpose into ``L``'s upper
    triangle (``L`` is then symmetric: :func:`_cholesky_solve` reads both triangles
    along rows); ``False`` when that matrix is not positive definite (or has a NaN).
    By hand: numba's ``np.linalg.cholesky`` raises instead of reporting.

    Row by row, :math:`L_{ij} = (G_{ij} - \sum_{k<j} L_{ik} L_{jk}) / L_{jj}` and
    :math:`L_{ii} = \sqrt{G_{ii} - s - \sum_{k<i} L_{ik}^2}`, each sum in the order of
    ``k``. The entries of a row are found four at a time: four sums that share
    :math:`L_{ik}` run side by side, each in its own order, then the few terms among
    the four themselves, so the result is the same to the bit as one entry at a time,
    without each addition waiting on the one before (which bounds a single running
    sum's speed). In one function: as a called kernel, the block ran slower than the
    plain loop."""
    n = G.shape[0]
    for i in range(n):
        j = 0
        while j + 3 < i:
            s0, s1, s2, s3 = G[i, j], G[i, j + 1], G[i, j + 2], G[i, j + 3]
            for k in range(j):
                a = L[i, k]
                s0 -= a * L[j, k]
                s1 -= a * L[j + 1, k]
                s2 -= a * L[j + 2, k]
                s3 -= a * L[j + 3, k]
            x0 = s0 / L[j, j]
            s1 -= x0 * L[j + 1, j]
            x1 = s1 / L[j + 1, j + 1]
            s2 -= x0 * L[j + 2, j]
            s2 -= x1 * L[j + 2, j + 1]
            x2 = s2 / L[j + 2, j + 2]
            s3 -= x0 * L[j + 3, j]
            s3 -= x1 * L[j + 3, j + 1]
            s3 -= x2 * L[j + 3, j + 2]
            x3 = s3 / L[j + 3, j + 3]
            L[i, j] = L[j, i] = x0
            L[i, j + 1] = L[j + 1, i] = x1
            L[i, j + 2] = L[j + 2, i] = x2
            L[i, j + 3] = L[j + 3, i] = x3
            j += 4
        while j < i:
            s = G[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = L[j, i] = s / L[j, j]
            j += 1
        s = G[i, i] - shift
        for k in range(i):
            s -= L[i, k] * L[i, k]
        if not s > 0.0:
            return False
        L[i, i] = np.sqrt(s)
    return True


@kernel
def _cholesky_solve(L, b, x):
    r""":math:`x = (L L^T)^{-1} b` into ``x`` (which may be ``b``), by the two
    triangular solves :math:`L z = b`, then :math:`L^T x = z`, in place. Both run
    along rows of ``L`` (contiguous memory): :math:`L z = b` column by column of
    :math:`L` as its rows in the upper triangle, which :func:`_cholesky` fills with
    :math:`L^T`, and :math:`L^T x = z` row by row of :math:`L`. Each unknown, once
    found, is taken out of the others' right-hand sides at once (a loop without a
    running sum, which the compiler vectorises), not summed up when its row comes."""
    n = b.size
    for i in range(n):
        x[i] = b[i]
    for k in range(n):  # L z = b: column k of L is row k of its mirror Lᵀ
        zk = x[k] / L[k, k]
        x[k] = zk
        for i in range(k + 1, n):
            x[i] -= L[k, i] * zk
    for i in range(n - 1, -1, -1):  # Lᵀ x = z: row i of L
        xi = x[i] / L[i, i]
        x[i] = xi
        for k in range(i):
            x[k] -= L[i, k] * xi


# Public names of the two Cholesky kernels, for compiled code in other modules
# (chester_qp.control.active_set).
cholesky = _cholesky
cholesky_solve = _cholesky_solve


@kernel
def reduce_rows(A, r, known, Z, M, b):
    r"""The stack in the free unknowns: with :math:`\Delta q = x_k + Z y`,
    :math:`M = A Z` and :math:`b = r - A x_k`."""
    rows, nv = A.shape
    ny = Z.shape[1]
    for i in range(rows):
        s = r[i]
        for j in range(nv):
            s -= A[i, j] * known[j]
        b[i] = s
        # Row by row of Z (contiguous), each M[i, c] summed over j in the same order
        # as a dot product would, so the result does not depend on the loop order. A
        # task's row is zero on the dofs that do not move its frame: a zero term
        # adds nothing and is skipped.
        for c in range(ny):
            M[i, c] = 0.0
        for j in range(nv):
            a = A[i, j]
            if a == 0.0:
                continue
            for c in range(ny):
                M[i, c] += a * Z[j, c]


# What a matrix product (a Gram matrix, a product in the hand-down) costs, in ns, as
# measured on the 2-core x86-64 machine that runs chester_qp's benchmarks: a compiled
# loop's multiply-add (~3 ns: these loops are too short for the compiler's vector
# code), and BLAS's (numpy's ``@``): a fixed ~3 µs a call, then ~0.1 ns a multiply-add.
# A level's rows in the freedom left above it are full (a humanoid's 37 posture rows
# over 23 directions: 31 µs by loops, 5 µs by BLAS); a stack's rows over the robot's
# dofs are mostly zeros (G1's 57 rows over 43 dofs, 9 % non-zero: 13 µs by loops over
# the non-zeros, 12 µs by BLAS over all); a level of 2 rows' products in the hand-down
# are a few hundred multiply-adds, well under one BLAS call.
_LOOP_NS = 3.0
_BLAS_CALL_NS = 3000.0
_BLAS_NS = 0.1


@kernel
def _product(A, B):
    r""":math:`A B`, by BLAS (numpy's ``@``) or, for a product of fewer
    multiply-adds than one BLAS call's fixed cost is worth (:data:`_LOOP_NS`,
    :data:`_BLAS_CALL_NS`, :data:`_BLAS_NS`: under about a thousand, a level of a few
    rows), by a loop along ``B``'s rows that skips ``A``'s zeros."""
    m, inner = A.shape
    n = B.shape[1]
    work = m * inner * n
    if _LOOP_NS * work > _BLAS_CALL_NS + _BLAS_NS * work:
        return A @ B
    out = np.zeros((m, n))
    for i in range(m):
        for p in range(inner):
            a = A[i, p]
            if a == 0.0:
                continue
            for j in range(n):
                out[i, j] += a * B[p, j]
    return out


@kernel
def _gram_upper(M, b, weights, G, g):
    r"""The upper triangle of :math:`G = M^T W^2 M` and :math:`g = -M^T W^2 b`, with
    :math:`W` the diagonal of ``weights`` (``(0,)``: :math:`W = I`); ``G``'s lower
    triangle is left undefined.

    A task's row is zero on the dofs that do not move it (a posture row has one
    non-zero, a foot's a few on a floating base): each row's non-zeros are gathered
    first, and either only their products are formed (about
    :math:`\tfrac12 \mathrm{nnz}^2` per row), row by row of ``M``, each entry summed
    over the rows in order as the column by column sums would be, or, when that
    costs more (:data:`_LOOP_NS` against :data:`_BLAS_CALL_NS`, :data:`_BLAS_NS`),
    :math:`(WM)^T (WM)` by BLAS. A NaN is not a zero: it still reaches the diagonal
    through its own term."""
    rows, n = M.shape
    weighted = weights.size > 0
    if _LOOP_NS * rows * n * (n + 1) // 2 <= _BLAS_CALL_NS:
        # Small enough that even full rows cost less by loops than one BLAS call: no
        # gathering (an arm's 15 rows over 9 dofs), each row's zeros skipped as met.
        for i in range(n):
            g[i] = 0.0
            for j in range(i, n):
                G[i, j] = 0.0
        for k in range(rows):
            w2 = weights[k] * weights[k] if weighted else 1.0
            for i in range(n):
                a = w2 * M[k, i]
                if a == 0.0:
                    continue
                g[i] -= a * b[k]
                for j in range(i, n):
                    G[i, j] += a * M[k, j]
        return
    index = np.empty((rows, n), dtype=np.int64)
    count = np.empty(rows, dtype=np.int64)
    products = 0
    for k in range(rows):
        c = 0
        for i in range(n):
            # Written always, kept by counting it: no branch to mispredict on rows
            # whose zeros fall anywhere (index has room for the row's n entries).
            index[k, c] = i
            c += M[k, i] != 0.0
        count[k] = c
        products += c * (c + 1) // 2
    if _LOOP_NS * products > _BLAS_CALL_NS + _BLAS_NS * rows * n * n:
        A = np.empty((rows, n))
        Ab = np.empty(rows)
        for k in range(rows):
            w = weights[k] if weighted else 1.0
            for i in range(n):
                A[k, i] = w * M[k, i]
            Ab[k] = w * b[k]
        G[:, :] = A.T @ A
        g[:] = -(A.T @ Ab)
        return
    for i in range(n):
        g[i] = 0.0
        for j in range(i, n):
            G[i, j] = 0.0
    for k in range(rows):
        w2 = weights[k] * weights[k] if weighted else 1.0
        bk = b[k]
        c = count[k]
        for p in range(c):
            i = index[k, p]
            a = w2 * M[k, i]
            g[i] -= a * bk
            for t in range(p, c):
                j = index[k, t]
                G[i, j] += a * M[k, j]


@kernel
def normal_equations(M, b, weights, damping, H, g):
    r"""The weighted least-squares QP's cost :math:`\tfrac12 y^T H y + g^T y`:
    :math:`H = M^T W^2 M + \varepsilon I`, :math:`g = -M^T W^2 b` with :math:`W` the
    diagonal of ``weights`` (:func:`_gram_upper`, mirrored)."""
    ny = M.shape[1]
    _gram_upper(M, b, weights, H, g)
    for i in range(ny):
        H[i, i] += damping
        for j in range(i + 1, ny):
            H[j, i] = H[i, j]


@kernel
def box_bounds(q, known, bounded, lower, upper, lo, hi):
    r"""Bounds of :math:`C y` for the joints ``bounded``: with :math:`s = q + x_k`,
    :math:`l - s_b \le C y \le h - s_b`."""
    for i in range(bounded.size):
        j = bounded[i]
        start = q[j] + known[j]
        lo[i] = lower[i] - start
        hi[i] = upper[i] - start


@kernel
def damped_pseudoinverse_step(J, rhs, qdot_s, gamma2, qdot):
    r"""The report's step over a block-diagonal :math:`J` (rows × columns):

    .. math:: \dot q = \dot q_s + J^T (J J^T + \gamma^2 I)^{-1} (v - J \dot q_s),

    which equals :math:`J^+ v + (I - J^+ J)\,\dot q_s` with
    :math:`J^+ = J^T (J J^T + \gamma^2 I)^{-1}`. Returns ``False`` (and leaves ``qdot``
    undefined) when :math:`J J^T + \gamma^2 I` is not positive definite (only at
    :math:`\gamma = 0` with a singular :math:`J`).
    """
    # By loops: the report's J is a dozen rows and columns, where BLAS's fixed cost
    # per call (numba's @) is most of the work.
    m, n = J.shape
    G = np.empty((m, m))
    residual = np.empty(m)
    for i in range(m):
        s = rhs[i]
        for c in range(n):
            s -= J[i, c] * qdot_s[c]
        residual[i] = s
        for k in range(i + 1):
            s = 0.0
            for c in range(n):
                s += J[i, c] * J[k, c]
            G[i, k] = s
            G[k, i] = s
    L = np.empty((m, m))
    if not _cholesky(G, -gamma2, L):
        return False
    x = np.empty(m)
    _cholesky_solve(L, residual, x)
    for c in range(n):
        s = qdot_s[c]
        for i in range(m):
            s += J[i, c] * x[i]
        qdot[c] = s
    return True


@kernel
def all_within(q, index, lower, upper):
    """Whether ``lower ≤ q[index] ≤ upper`` everywhere (``False`` on NaN)."""
    for i in range(index.size):
        v = q[index[i]]
        if not (lower[i] <= v <= upper[i]):
            return False
    return True


@kernel
def prescribe(q, index, values, lower, upper, dq):
    r"""Set :math:`\Delta q_i = v_i - q_i` on the prescribed joints ``index`` and return
    whether every :math:`v_i` lies in :math:`[l_i, h_i]`."""
    inside = True
    for i in range(index.size):
        j = index[i]
        dq[j] = values[i] - q[j]
        if not (lower[i] <= values[i] <= upper[i]):
            inside = False
    return inside


@kernel
def coupled_change(q, dq_fixed, C, value, C_pinv, free, known):
    r"""The known part of the step with couplings :math:`C q = v`:
    :math:`x_k = \Delta q_X` on the fixed joints and, on the free ones,
    :math:`C_F^+ (v - C (q + \Delta q_X))`, the least change that holds them."""
    n = q.size
    for j in range(n):
        known[j] = dq_fixed[j]
    residual = np.empty(C.shape[0])
    for i in range(C.shape[0]):
        s = value[i]
        for j in range(n):
            s -= C[i, j] * (q[j] + dq_fixed[j])
        residual[i] = s
    for k in range(free.size):
        s = 0.0
        for i in range(C.shape[0]):
            s += C_pinv[k, i] * residual[i]
        known[free[k]] = s


@kernel
def step_change(known, Z, y, dq):
    r""":math:`\Delta q = x_k + Z y` into ``dq``."""
    n, ny = Z.shape
    for j in range(n):
        s = known[j]
        for c in range(ny):
            s += Z[j, c] * y[c]
        dq[j] = s


@kernel
def restore_and_clip(q, q_next, locked, clip, clip_lower, clip_upper):
    r"""``q_next`` with the coordinates ``locked`` restored exactly from ``q`` and the
    coordinates ``clip`` clipped into ``[clip_lower, clip_upper]`` (a solver's
    round-off past a limit), in place. Returns :func:`squares_finite` of the result
    (the step's check that it is finite, in the same pass)."""
    for i in range(locked.size):
        q_next[locked[i]] = q[locked[i]]
    for i in range(clip.size):
        j = clip[i]
        q_next[j] = min(max(q_next[j], clip_lower[i]), clip_upper[i])
    return squares_finite(q_next)


@kernel
def finish_step(q, known, Z, y, locked, clip, clip_lower, clip_upper, dq, q_next):
    r""":math:`\Delta q = x_k + Z y` and :math:`q^+ = q + \Delta q`, with the locked
    joints restored exactly and the joints ``clip`` clipped into their limits (solver
    round-off): :func:`step_change` and :func:`restore_and_clip` for a robot whose
    coordinates are its dofs. Returns :func:`squares_finite` of :math:`q^+`."""
    step_change(known, Z, y, dq)
    for j in range(q.size):
        q_next[j] = q[j] + dq[j]
    return restore_and_clip(q, q_next, locked, clip, clip_lower, clip_upper)


@kernel
def clamp_bounds(lower, upper, big, lo, hi):
    """``lo, hi = max(lower, -big), min(upper, big)``: infinite bounds as finite ones
    (NaN stays NaN, for the backend to refuse)."""
    for i in range(lower.size):
        lo[i] = -big if lower[i] < -big else lower[i]
        hi[i] = big if upper[i] > big else upper[i]


@kernel
def level_cost(MN, r, damping, penalty, G, H, g):
    r"""A priority level's QP cost in its freedom :math:`u`: :math:`G = (MN)^T MN`,
    :math:`H = G + P + \varepsilon I` and :math:`g = -(MN)^T r`, with :math:`P` the
    hand-over penalty of the levels above (``penalty`` of shape ``(0, 0)`` for none).
    :math:`G` as :func:`normal_equations`' (:func:`_gram_upper`, unweighted); ``G``
    of shape ``(0, 0)`` when only :math:`H` and :math:`g` are wanted (the same
    numbers: the Gram sums are then formed in :math:`H`'s upper triangle, each read
    before it is changed)."""
    dim = MN.shape[1]
    keep = G.shape[0] > 0
    gram = G if keep else H
    _gram_upper(MN, r, np.zeros(0), gram, g)
    has_penalty = penalty.shape[0] > 0
    for i in range(dim):
        for j in range(i, dim):
            s = gram[i, j]
            if keep:
                G[j, i] = s
            H[i, j] = H[j, i] = s
            if has_penalty:
                H[i, j] += penalty[i, j]
                if j != i:
                    H[j, i] += penalty[j, i]
        H[i, i] += damping


@kernel
def integrate_and_couple(q, columns, qdot, dt, C, value, dependent, C_pinv):
    r"""The report's integration, in place: :math:`q_c \mathrel{+}= \Delta t\,\dot q` on
    ``columns``, then the couplings :math:`C q = v` set by their ``dependent`` joints,
    :math:`q_d \mathrel{-}= C_d^+ (C q - v)` (``C`` with no rows: none). Returns
    whether the result is finite."""
    for i in range(columns.size):
        q[columns[i]] += dt * qdot[i]
    couplings = C.shape[0]
    if couplings > 0:
        residual = np.empty(couplings)
        for i in range(couplings):  # C q − v by a loop: a few short rows
            s = 0.0
            for j in range(q.size):
                s += C[i, j] * q[j]
            residual[i] = s - value[i]
        for k in range(dependent.size):
            s = 0.0
            for i in range(couplings):
                s += C_pinv[k, i] * residual[i]
            q[dependent[k]] -= s
    for j in range(q.size):
        if not np.isfinite(q[j]):
            return False
    return True


@kernel
def box_columns(C):
    """For each row of ``C``, the column of its only non-zero entry (a joint limit's
    row), or -1 for a row with none or more than one."""
    rows, n = C.shape
    box = np.full(rows, -1, dtype=np.int64)
    for i in range(rows):
        for j in range(n):
            if C[i, j] != 0.0:
                if box[i] >= 0:
                    box[i] = -1
                    break
                box[i] = j
    return box


@kernel
def _rows_times(A, box, N, y, AN, Ay):
    r""":math:`AN = A N` and :math:`Ay = A y`, row by row of ``A``: its zero entries
    (a task's row has none on the dofs that do not move it) add nothing and are
    skipped. A row whose only non-zero :math:`a` is in column ``box[i]`` (``box`` from
    :func:`box_columns`, or of size 0 for no such knowledge) is the gather
    :math:`a N_{j,:}`, :math:`a y_j`: the same numbers as the sum of that one
    product and zeros, but for the sign of an exact zero."""
    rows, n = A.shape
    dim = N.shape[1]
    boxed = box.size > 0
    for i in range(rows):
        j = box[i] if boxed else -1
        if j >= 0:
            a = A[i, j]
            for c in range(dim):
                AN[i, c] = a * N[j, c]
            Ay[i] = a * y[j]
            continue
        s = 0.0
        for c in range(dim):
            AN[i, c] = 0.0
        for j in range(n):
            a = A[i, j]
            if a == 0.0:
                continue
            s += a * y[j]
            for c in range(dim):
                AN[i, c] += a * N[j, c]
        Ay[i] = s


@kernel
def restrict_level(M, b, N, y, C, lower, upper, MN, r, CN, lo, hi):
    r"""A lower level in the freedom :math:`y = y_p + N u` left by the levels above:
    :math:`MN = M N`, :math:`r = b - M y_p`, :math:`CN = C N` and the bounds
    :math:`\min(l - C y_p, 0) \le CN\,u \le \max(h - C y_p, 0)` (``y_p`` satisfies
    them up to round-off; widening them by that much keeps :math:`u = 0` feasible).
    :func:`restrict_boxed_level` with ``C``'s :func:`box_columns`."""
    restrict_boxed_level(M, b, N, y, C, box_columns(C), lower, upper, MN, r, CN, lo, hi)


@kernel
def restrict_boxed_level(M, b, N, y, C, box, lower, upper, MN, r, CN, lo, hi):
    r""":func:`restrict_level` with ``C``'s :func:`box_columns` given (found once for
    every level of a cascade): a joint limit's row of :math:`CN` is a scaled row of
    :math:`N`, gathered, not summed."""
    _rows_times(M, np.zeros(0, dtype=np.int64), N, y, MN, r)
    for i in range(r.size):
        r[i] = b[i] - r[i]
    if C.shape[0] > 0:
        slack = np.empty(C.shape[0])
        _rows_times(C, box, N, y, CN, slack)
        for i in range(slack.size):
            lo[i] = min(lower[i] - slack[i], 0.0)
            hi[i] = max(upper[i] - slack[i], 0.0)


@kernel
def _new_penalty(W, penalty, price):
    r"""The price the levels below pay for the directions ``W`` a level leaves them:
    :math:`P' = W^T P W + \operatorname{diag}(\text{price})` (``penalty`` of shape
    ``(0, 0)`` for none). Shape ``(0, 0)`` again when that is zero: a level that only
    hands down null directions (most, on a robot with more dofs than its top level has
    rows) sets no price, and the levels below then add none."""
    count = price.size
    if penalty.shape[0] == 0:
        priced = False
        for c in range(count):
            if price[c] != 0.0:
                priced = True
        if not priced:
            return np.zeros((0, 0))
        P = np.zeros((count, count))
    else:
        P = _product(_product(W.T, penalty), W)
    for c in range(count):
        P[c, c] += price[c]
    return P


@kernel
def hand_down(G, rows, sigma0, sv_tolerance, N, penalty):
    r"""What a level leaves to the levels below it: its weak directions and their price.

    With :math:`G = (MN)^T MN` (``rows`` rows), the directions :math:`W` (orthonormal
    columns) along which :math:`\sigma \le \max(\sigma_0, \tau \sigma_{max})` with
    :math:`\tau = \max(\text{sv\_tolerance}, 10^{-8})` (the precision of σ from σ²),
    or within an eigensolver's round-off of 0, stay free: the new freedom is
    :math:`N W`, and the levels below pay
    :math:`\tfrac12 u^T P' u` with :math:`P' = W^T P W + \operatorname{diag}(\sigma^2 /
    (\sigma_0^2 - \sigma^2))` for using them (no term where :math:`\sigma \ge \sigma_0`;
    :math:`\sigma = 0` where :math:`\sigma^2 \le 10^{-13} \sigma_{max}^2`, an
    eigensolver's round-off). Most steps have no weak direction at all, which a
    Cholesky factorisation of :math:`G - s I` tells without an eigensolve, with
    :math:`s` at least that threshold (:math:`\sigma_0^2`, or a fraction of
    :math:`\operatorname{tr} G \ge \sigma_{max}^2`).

    ``N`` of shape ``(0, 0)`` stands for the identity, ``penalty`` of shape ``(0, 0)``
    for none. Returns ``(N W, P')``.
    """
    dim = G.shape[0]
    n = dim if N.shape[0] == 0 else N.shape[0]
    sigma0_2 = sigma0 * sigma0
    # The test must not miss a weak direction: its shift is at least the threshold
    # below (trace(G) ≥ σ²_max).
    relative = max(max(sv_tolerance, 1e-8) ** 2, 1e-13) * np.trace(G)
    if rows >= dim and _cholesky(G, max(sigma0_2, relative), np.empty((dim, dim))):
        return np.zeros((n, 0)), np.zeros((0, 0))
    sigma2, V = np.linalg.eigh(G)
    top = max(sigma2[-1], 0.0)
    floor = max(sigma0, max(sv_tolerance, 1e-8) * np.sqrt(top))
    # At σ₀ = 0 the floor can sit below the eigensolver's round-off: a direction
    # within it (which is then exactly null, below) is weak whatever the floor.
    weak = np.flatnonzero(sigma2 <= max(floor * floor, 1e-13 * top))
    W = np.empty((dim, weak.size))
    price = np.zeros(weak.size)
    for c in range(weak.size):
        W[:, c] = V[:, weak[c]]
        s2 = sigma2[weak[c]]
        if s2 <= 1e-13 * top:
            s2 = 0.0
        gap = sigma0_2 - s2
        if gap > 1e-12 * sigma0_2:
            price[c] = s2 / gap
    return (W if N.shape[0] == 0 else N @ W), _new_penalty(W, penalty, price)


@kernel
def _reflectors(B, R):
    r"""A Householder QR of :math:`B^T` (``B`` is ``m × n``, :math:`m \le n`) in
    LAPACK's compact WY form: ``(V, T)`` with :math:`Q = I - V^T T V` orthogonal
    (``V``'s row :math:`j` the reflection vector :math:`v_j`, zero before :math:`j`;
    ``T`` upper triangular, dlarft's) and :math:`R` (``m × m``, upper triangular,
    into ``R``) with :math:`B^T = Q_{:, :m} R`. The last :math:`n - m` columns of
    :math:`Q` are orthogonal to every row of ``B`` (to round-off), whatever its rank
    (a zero column of :math:`B^T` gets no reflection). Worked on ``B``'s rows so that
    every inner loop runs over contiguous memory."""
    m, n = B.shape
    work = B.copy()  # row c is column c of Bᵀ, reflected in place
    V = np.zeros((m, n))
    tau = np.zeros(m)
    for j in range(m):
        norm = 0.0
        for i in range(j, n):
            norm += work[j, i] * work[j, i]
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        # The reflection maps the column onto -sign(a_jj) ‖a‖ e_j: no cancellation,
        # and v = a - alpha e_j has ‖v‖² = 2 ‖a‖ (‖a‖ + |a_jj|) exactly (no sum).
        alpha = -norm if work[j, j] >= 0.0 else norm
        for i in range(j, n):
            V[j, i] = work[j, i]
        V[j, j] -= alpha
        tau[j] = 1.0 / (norm * (norm + abs(work[j, j])))
        # The columns' products with v_j are independent sums: four side by side (each
        # in its own order, so the same to the bit), then their updates.
        c = j + 1
        while c + 3 < m:
            s0 = s1 = s2 = s3 = 0.0
            for i in range(j, n):
                v = V[j, i]
                s0 += v * work[c, i]
                s1 += v * work[c + 1, i]
                s2 += v * work[c + 2, i]
                s3 += v * work[c + 3, i]
            s0, s1, s2, s3 = s0 * tau[j], s1 * tau[j], s2 * tau[j], s3 * tau[j]
            for i in range(j, n):
                v = V[j, i]
                work[c, i] -= s0 * v
                work[c + 1, i] -= s1 * v
                work[c + 2, i] -= s2 * v
                work[c + 3, i] -= s3 * v
            c += 4
        while c < m:
            s = 0.0
            for i in range(j, n):
                s += V[j, i] * work[c, i]
            s *= tau[j]
            for i in range(j, n):
                work[c, i] -= s * V[j, i]
            c += 1
        work[j, j] = alpha  # what the reflection makes of its own column (R reads no more)
    for i in range(m):
        for c in range(m):
            R[i, c] = work[c, i] if c >= i else 0.0
    # Q = H_0 H_1 … H_{m-1} = I - Vᵀ T V: two matrix products instead of m rank-one
    # updates wherever Q is applied. T (dlarft's recurrence) needs v_c · v_j for
    # c < j only, both zero before j: by loops, a fraction of the full V Vᵀ.
    T = np.zeros((m, m))
    overlap = np.empty(m)
    for j in range(m):
        T[j, j] = tau[j]
        for c in range(j):
            s = 0.0
            for i in range(j, n):
                s += V[c, i] * V[j, i]
            overlap[c] = s
        for k in range(j):
            s = 0.0
            for c in range(k, j):
                s += T[k, c] * overlap[c]
            T[k, j] = -tau[j] * s
    return V, T


@kernel
def _householder_basis(B, R, Q):
    r"""The whole orthonormal basis :math:`Q` (``n × n``) of :func:`_reflectors`,
    whose first ``m`` columns span the rows of ``B``, into ``Q``, and ``R``."""
    V, T = _reflectors(B, R)
    Q[:, :] = -(V.T @ (T @ V))
    for i in range(Q.shape[0]):
        Q[i, i] += 1.0


@kernel
def used_columns(MN, out):
    """The columns of ``MN`` not exactly zero in every row, in order, into
    ``out[:count]``; returns ``count``."""
    rows, dim = MN.shape
    count = 0
    for c in range(dim):
        for i in range(rows):
            if MN[i, c] != 0.0:
                out[count] = c
                count += 1
                break
    return count


@kernel
def hand_down_rows(MN, sigma0, sv_tolerance, N, penalty):
    r""":func:`hand_down` for a level with fewer rows than free directions, worked in
    the level's row space: the same freedom and price, from a QR factorisation and an
    eigensolve of ``rows × rows`` matrices instead of ``dim × dim``.

    With the Householder QR :math:`(MN)^T = Q_1 R` and :math:`Q = [Q_1\ Q_2]`
    orthogonal (:func:`_reflectors`), :math:`MN\,Q_2 = 0` and
    :math:`MN\,Q_1 = R^T`: the directions of :math:`Q_2` have :math:`\sigma = 0`, and
    the others' :math:`\sigma^2` and right singular vectors are the eigenvalues
    :math:`\sigma^2` and :math:`Q_1 U` of :math:`R R^T = U \operatorname{diag}(\sigma^2)
    U^T` (the non-zero eigenvalues of :math:`G = (MN)^T MN`, whose trace it shares).
    The weak directions are :math:`W = [Q_2\ \ Q_1 U_{weak}]`, with the thresholds,
    prices and Cholesky test of :func:`hand_down` (the test on :math:`R R^T`: it
    passes when only :math:`Q_2` is weak). :math:`W` spans the same space as
    :func:`hand_down`'s; only the basis of the null directions differs (any
    orthonormal one: their price is 0, and :math:`W^T P W` follows the basis), so the
    levels below find the same step.

    :math:`Q` is never formed: with :math:`Q = I - V^T T V`,
    :math:`N Q_2 = N_{:, m:} - (N V^T)(T V_{:, m:})`, a fraction of the work of
    :math:`N Q` when the rows are few (a centre of mass's 2 among 23 directions).

    A level at the top (``N`` the identity, no price) whose rows are exactly zero on
    some unknowns (a foot's rows on the joints of the other limbs) leaves each of
    those unknowns free as it is, :math:`e_j` (:math:`MN\,e_j = 0`, price 0): the
    factorisation is of the rows' other columns only (:func:`_hand_down_in_rows`;
    G1's feet: 12 rows on 18 of 43 unknowns), their directions first, then the
    :math:`e_j` in the order of the unknowns.

    ``N`` of shape ``(0, 0)`` stands for the identity, ``penalty`` of shape ``(0, 0)``
    for none. Returns ``(N W, P')``.
    """
    rows, dim = MN.shape
    if N.shape[0] > 0 or penalty.shape[0] > 0:
        return _hand_down_in_rows(MN, sigma0, sv_tolerance, N, penalty)
    support = np.empty(dim, dtype=np.int64)
    count = used_columns(MN, support)
    if count == dim or count <= rows:
        return _hand_down_in_rows(MN, sigma0, sv_tolerance, N, penalty)
    used = np.zeros(dim, dtype=np.bool_)
    for a in range(count):
        used[support[a]] = True
    compact = np.empty((rows, count))
    for i in range(rows):
        for a in range(count):
            compact[i, a] = MN[i, support[a]]
    W_used, P_used = _hand_down_in_rows(compact, sigma0, sv_tolerance, N, penalty)
    kept = W_used.shape[1]
    W = np.zeros((dim, kept + dim - count))
    for a in range(count):
        for c in range(kept):
            W[support[a], c] = W_used[a, c]
    c = kept
    for j in range(dim):
        if not used[j]:
            W[j, c] = 1.0
            c += 1
    if P_used.shape[0] == 0:
        return W, P_used
    P = np.zeros((W.shape[1], W.shape[1]))
    P[:kept, :kept] = P_used
    return W, P


@kernel
def _hand_down_in_rows(MN, sigma0, sv_tolerance, N, penalty):
    """:func:`hand_down_rows`' factorisation of all of ``MN``'s columns (arguments
    and return as it)."""
    rows, dim = MN.shape
    R = np.empty((rows, rows))
    V, T = _reflectors(MN, R)
    K = _product(R, R.T)
    sigma0_2 = sigma0 * sigma0
    relative = max(max(sv_tolerance, 1e-8) ** 2, 1e-13) * np.trace(K)
    sigma2 = np.zeros(rows)
    U = np.zeros((rows, rows))
    weak = np.zeros(0, dtype=np.int64)
    if not _cholesky(K, max(sigma0_2, relative), np.empty((rows, rows))):
        values, vectors = np.linalg.eigh(K)
        sigma2[:] = values
        U[:, :] = vectors
        top = max(sigma2[-1], 0.0)
        floor = max(sigma0, max(sv_tolerance, 1e-8) * np.sqrt(top))
        weak = np.flatnonzero(sigma2 <= max(floor * floor, 1e-13 * top))
        for c in range(weak.size):  # an eigensolver's round-off of 0 is 0
            if sigma2[weak[c]] <= 1e-13 * top:
                sigma2[weak[c]] = 0.0
    free = dim - rows
    count = weak.size + free
    price = np.zeros(count)
    for c in range(weak.size):
        s2 = sigma2[weak[c]]
        gap = sigma0_2 - s2
        if gap > 1e-12 * sigma0_2:
            price[free + c] = s2 / gap
    identity = N.shape[0] == 0
    # W, the directions handed down in this level's freedom, is needed as it is only
    # for the identity (it is then the new N) or to carry a price from above.
    explicit = identity or penalty.shape[0] > 0 or weak.size > 0
    TV = _product(T, V)
    TV_free = np.ascontiguousarray(TV[:, rows:])
    # Not explicit: nothing is priced, and _new_penalty reads only the (zero) prices.
    W = np.zeros((dim if explicit else 0, count))
    if explicit:
        W[:, :free] = -(V.T @ TV_free)
        for c in range(free):
            W[rows + c, c] += 1.0
        if weak.size > 0:
            Q1 = -(V.T @ np.ascontiguousarray(TV[:, :rows]))
            for i in range(rows):
                Q1[i, i] += 1.0
            Uw = np.empty((rows, weak.size))
            for c in range(weak.size):
                Uw[:, c] = U[:, weak[c]]
            W[:, free:] = Q1 @ Uw
    P = _new_penalty(W, penalty, price)
    if identity:
        return W, P
    if weak.size > 0:
        return N @ W, P
    # N Vᵀ with Vᵀ as a C-ordered copy: numba's product of N with the transposed view
    # took about twice as long (43 × 29 by 29 × 6: 4.4 µs against 2.4 µs, the copy
    # included); a product that starts from Vᵀ (W above) is faster with the view.
    return N[:, rows:] - (N @ np.ascontiguousarray(V.T)) @ TV_free, P


@kernel
def meets_rows(C, lower, upper, u):
    r"""Whether :math:`l \le C u \le h`, row by row (``C`` with no rows: yes; a NaN
    anywhere: no)."""
    n = u.size
    for i in range(C.shape[0]):
        s = 0.0
        for j in range(n):
            s += C[i, j] * u[j]
        if not (lower[i] <= s <= upper[i]):
            return False
    return True


@kernel
def free_minimiser(H, g, C, lower, upper, u):
    r"""The unconstrained minimiser of :math:`\tfrac12 u^T H u + g^T u`,
    :math:`u = -H^{-1} g` (a Cholesky factorisation), into ``u``, and whether it
    meets :math:`l \le C u \le h` (``C`` with no rows: nothing to meet). ``False``
    when it does not, or when :math:`H` is not positive definite or anything is NaN
    (``u`` is then undefined). When ``True``, ``u`` is the QP's solution: a convex
    QP whose free minimiser is feasible has no active constraint."""
    n = g.size
    L = np.empty((n, n))
    if not _cholesky(H, 0.0, L):
        return False
    _cholesky_solve(L, -g, u)
    for i in range(n):
        if not np.isfinite(u[i]):
            return False
    return meets_rows(C, lower, upper, u)


@kernel
def row_space_factor(MN, damping, L):
    r"""The lower Cholesky factor of a level's row-space matrix
    :math:`K = MN\,(MN)^T + \varepsilon I` (``rows × rows``) into ``L`` (as
    :func:`cholesky` leaves it), and whether it exists. Each entry of :math:`K` is
    summed along the columns in order, over the columns that are not exactly zero in
    every row (a top level's feet rows leave most of a humanoid's unknowns untouched:
    their terms are all zeros, and skipping them leaves every sum as it was); four
    entries side by side (independent sums: the same to the bit as one by one)."""
    rows, dim = MN.shape
    used = np.empty(dim, dtype=np.int64)
    count = used_columns(MN, used)
    K = np.empty((rows, rows))
    for i in range(rows):
        j = 0
        while j + 3 <= i:
            s0 = s1 = s2 = s3 = 0.0
            for t in range(count):
                c = used[t]
                a = MN[i, c]
                s0 += a * MN[j, c]
                s1 += a * MN[j + 1, c]
                s2 += a * MN[j + 2, c]
                s3 += a * MN[j + 3, c]
            K[i, j] = K[j, i] = s0
            K[i, j + 1] = K[j + 1, i] = s1
            K[i, j + 2] = K[j + 2, i] = s2
            K[i, j + 3] = K[j + 3, i] = s3
            j += 4
        while j <= i:
            s = 0.0
            for t in range(count):
                c = used[t]
                s += MN[i, c] * MN[j, c]
            K[i, j] = K[j, i] = s
            j += 1
        K[i, i] += damping
    return _cholesky(K, 0.0, L)


@kernel
def row_space_times(MN, L, v, out):
    r""":math:`(MN)^T K^{-1} v` into ``out`` (``(dim,)``), with ``L`` the factor of
    :math:`K` from :func:`row_space_factor` and ``v`` of one entry per row: the
    level's free minimiser for :math:`v = r`."""
    rows, dim = MN.shape
    z = np.empty(rows)
    _cholesky_solve(L, v, z)
    for c in range(dim):
        out[c] = 0.0
    for i in range(rows):
        zi = z[i]
        for c in range(dim):
            out[c] += MN[i, c] * zi


@kernel
def row_space_minimiser(MN, r, damping, C, lower, upper, u):
    r""":func:`free_minimiser` of a level's cost without a price from above,
    :math:`H = (MN)^T MN + \varepsilon I`, :math:`g = -(MN)^T r`, worked in the row
    space: :math:`u = (MN)^T (MN\,(MN)^T + \varepsilon I)^{-1} r` (the same
    minimiser, from a ``rows × rows`` factorisation instead of ``dim × dim``: a
    humanoid's feet, 12 rows among 35 dofs; :func:`row_space_factor`,
    :func:`row_space_times`). Into ``u``; whether it is finite and meets
    :math:`l \le C u \le h` (``C`` with no rows: nothing to meet)."""
    rows, dim = MN.shape
    L = np.empty((rows, rows))
    if not row_space_factor(MN, damping, L):
        return False
    row_space_times(MN, L, r, u)
    for c in range(dim):
        if not np.isfinite(u[c]):
            return False
    return meets_rows(C, lower, upper, u)


@kernel
def squares_finite(v):
    r"""Whether :math:`\sum_i v_i^2` is finite: every value finite and none beyond
    about 1e154 (a sum that overflows raises no floating-point warning here)."""
    s = 0.0
    for i in range(v.size):
        s += v[i] * v[i]
    return np.isfinite(s)


@kernel
def rows_squares_finite(table):
    """Whether :func:`squares_finite` holds for every row of a 2-D ``table``: the same
    sums, row by row, in one call (a run's tables of prescribed values, checked once
    instead of a call per step)."""
    for k in range(table.shape[0]):
        if not squares_finite(table[k]):
            return False
    return True
