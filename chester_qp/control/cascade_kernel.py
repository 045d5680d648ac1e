r"""The strict cascade's levels in one compiled call.

:class:`~chester_qp.control.hierarchy.CompiledCascade` prepares a stack's levels once
and solves them at every step through :func:`cascade_levels`, which runs
:func:`~chester_qp.control.hierarchy.solve_cascade`'s level-by-level work (restrict,
cost, solve, hand down; the kernels of :mod:`chester_qp.kernels`) for as many levels as
it can without Python, and stops where a level's QP needs a backend.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from ..kernels import (
    box_columns,
    hand_down,
    hand_down_rows,
    level_cost,
    restrict_boxed_level,
    row_space_minimiser,
)
from .active_set import holds_any, row_space_guess, warm_dense_qp

__all__ = ["cascade_levels", "cascade_stop", "cascade_stop_size", "keep_freedom"]


@kernel
def cascade_levels(
    M, b, starts, first, y, state, N_store, P_store, C, lower, upper, damping, sigma0,
    sv_tolerance, free, freedom, stop, working, box,
):  # fmt: skip
    r"""The strict cascade's levels from ``first`` on, in one call, for levels without
    inequality rows: each level restricted to the freedom :math:`y + N u` left above
    (:func:`restrict_boxed_level`), its QP solved, on the levels ``free`` marks (those
    whose first backend is exact), by the compiled dual active-set method
    (:func:`~chester_qp.control.active_set.warm_dense_qp`, from the bounds its last
    answer held) on its cost (:func:`level_cost`), or, for a level with fewer rows
    than freedom and no price from above, first in the row space, without a
    ``dim × dim`` cost: by the unconstrained minimiser (:func:`row_space_minimiser`)
    when its last answer held no bound, else from that answer's bounds
    (:func:`~chester_qp.control.active_set.row_space_guess`); then
    :math:`y \mathrel{+}= N u` (in place), and its weak directions handed down
    (:func:`hand_down`, :func:`hand_down_rows`), as
    :func:`chester_qp.control.hierarchy.solve_cascade` does level by level.

    Level :math:`k`'s rows are ``starts[k]:starts[k + 1]`` of ``M`` and ``b``. The
    freedom and price kept between levels (and calls) live in ``N_store`` and
    ``P_store`` (flat, ``ny²`` each), their sizes in ``state``: ``state[0]`` columns
    of ``N`` (``-1``: the identity, nothing fixed yet, ``y = 0``), ``state[1]`` the
    size of the price (0: none). ``freedom[k]`` receives the level's dimension as it
    starts.

    Returns the number of levels when every level was solved, else the first level
    ``k`` whose QP is left to a backend (not exact, or the active-set method failed),
    with its pieces in ``stop`` (flat): :math:`H`, :math:`g`, :math:`CN`,
    :math:`lo`, :math:`hi`, :math:`MN` and :math:`G = (MN)^T MN`, one after the
    other (see :func:`cascade_stop`), for a backend and the hand-down.
    ``working[k]`` keeps the sides level :math:`k`'s hard rows were held at in its
    last answer, the start of its next one
    (:func:`~chester_qp.control.active_set.warm_dense_qp`; all 0 after a level
    solved without an active bound). (Arrays are
    passed in, not returned: handing a new array back to Python costs more than most
    of a level's arithmetic.) ``box`` is ``C``'s :func:`box_columns`, found here when
    its size is not ``C``'s number of rows (a caller whose ``C`` is the same at every
    step finds it once).
    """
    levels = starts.size - 1
    ny = y.size
    no_multipliers = np.zeros(0)  # the levels' multipliers are not kept
    if box.size != C.shape[0]:  # the joint limits' columns, for every level's restriction
        box = box_columns(C)
    for k in range(first, levels):
        identity = state[0] < 0
        dim = ny if identity else state[0]
        freedom[k] = dim
        if dim == 0:
            continue
        N = N_store[: ny * max(dim, 0)].reshape((ny, dim))
        priced = state[1]
        penalty = P_store[: priced * priced].reshape((priced, priced))
        Mk, bk = M[starts[k] : starts[k + 1]], b[starts[k] : starts[k + 1]]
        rows = Mk.shape[0]
        if identity:
            MN, r, CN, lo, hi = Mk, bk, C, lower, upper
        else:
            MN, r = np.empty((rows, dim)), np.empty(rows)
            CN, lo, hi = np.empty((C.shape[0], dim)), np.empty(C.shape[0]), np.empty(C.shape[0])
            restrict_boxed_level(Mk, bk, N, y, C, box, lower, upper, MN, r, CN, lo, hi)
        u = np.empty(dim)
        # Without a price from above, a level with fewer rows than freedom is solved in
        # its row space, and its hand-down needs only MN: no dim × dim work at all
        # unless a bound is active.
        in_rows = free[k] and priced == 0 and rows < dim
        G = np.empty((0, 0))
        if not (in_rows and _row_space_answer(MN, r, damping[k], CN, lo, hi, u, working[k])):
            # G itself only for a full hand-down below (or a stop, where it is formed
            # then): the levels with few rows hand down from MN.
            full = k + 1 < levels and rows >= dim
            G = np.empty((dim, dim)) if full else np.empty((0, 0))
            H, g = np.empty((dim, dim)), np.empty(dim)
            level_cost(MN, r, damping[k], penalty, G, H, g)
            solved = (
                free[k] and warm_dense_qp(H, g, CN, lo, hi, 0, u, no_multipliers, working[k]) >= 0
            )
            if not solved:
                if not full:
                    G = np.empty((dim, dim))
                    level_cost(MN, r, damping[k], penalty, G, np.empty((dim, dim)), np.empty(dim))
                _keep_stop(H, g, CN, lo, hi, MN, G, stop)
                return k
        if identity:
            y[:] = u
        else:
            _add_product(N, u, y)
        if k + 1 < levels and rows > 0:
            basis = np.zeros((0, 0)) if identity else N
            if rows < dim:
                N_new, P_new = hand_down_rows(MN, sigma0[k], sv_tolerance, basis, penalty)
            else:
                N_new, P_new = hand_down(G, rows, sigma0[k], sv_tolerance, basis, penalty)
            keep_freedom(N_new, P_new, state, N_store, P_store)
    return levels


@kernel
def _row_space_answer(MN, r, damping, C, lower, upper, u, working):
    """Whether a level of fewer rows than freedom and no price from above is solved in
    its row space, into ``u``, without a ``dim × dim`` cost: by its unconstrained
    minimiser (:func:`row_space_minimiser`) when its last answer held no bound (then
    ``working``, the next start, is emptied), else from the bounds that answer held
    (:func:`~chester_qp.control.active_set.row_space_guess`: a level whose last answer
    held a bound most likely holds it again, and its guess is tried without the free
    minimiser's attempt)."""
    if not holds_any(working):
        if not row_space_minimiser(MN, r, damping, C, lower, upper, u):
            return False
        working[:] = 0.0
        return True
    return row_space_guess(MN, r, damping, C, lower, upper, u, np.zeros(0), working)


@kernel
def _add_product(N, u, y):
    r""":math:`y \mathrel{+}= N u`, each row's sum in the order of the columns, four
    rows side by side (independent sums: the same to the bit as one by one)."""
    ny, dim = N.shape
    i = 0
    while i + 3 < ny:
        s0 = s1 = s2 = s3 = 0.0
        for c in range(dim):
            uc = u[c]
            s0 += N[i, c] * uc
            s1 += N[i + 1, c] * uc
            s2 += N[i + 2, c] * uc
            s3 += N[i + 3, c] * uc
        y[i] += s0
        y[i + 1] += s1
        y[i + 2] += s2
        y[i + 3] += s3
        i += 4
    while i < ny:
        s = 0.0
        for c in range(dim):
            s += N[i, c] * u[c]
        y[i] += s
        i += 1


@kernel
def keep_freedom(N, penalty, state, N_store, P_store):
    """A hand-down's freedom ``N`` and price into the stores of
    :func:`cascade_levels` (flat, row by row) and their sizes into ``state``."""
    columns, priced = N.shape[1], penalty.shape[0]
    state[0], state[1] = columns, priced
    N_store[: N.size] = N.ravel()
    P_store[: priced * priced] = penalty.ravel()


@kernel
def _keep_stop(H, g, CN, lo, hi, MN, G, stop):
    """The stopped level's pieces into ``stop``, one after the other (the order
    :func:`cascade_stop` reads)."""
    at = _put(H.ravel(), stop, 0)
    at = _put(g, stop, at)
    at = _put(CN.ravel(), stop, at)
    at = _put(lo, stop, at)
    at = _put(hi, stop, at)
    at = _put(MN.ravel(), stop, at)
    _put(G.ravel(), stop, at)


@kernel
def _put(part, stop, at):
    for i in range(part.size):
        stop[at + i] = part[i]
    return at + part.size


def cascade_stop(stop, dim, hard_rows, rows):
    """Views of the pieces :func:`cascade_levels` left in ``stop`` for a level of
    ``dim`` free directions, ``hard_rows`` hard inequalities and ``rows`` rows:
    ``(H, g, CN, lo, hi, MN, G)``. Its size: :func:`cascade_stop_size`."""
    sizes = [dim * dim, dim, hard_rows * dim, hard_rows, hard_rows, rows * dim]
    ends = np.cumsum(sizes)
    H = stop[: ends[0]].reshape(dim, dim)
    g = stop[ends[0] : ends[1]]
    CN = stop[ends[1] : ends[2]].reshape(hard_rows, dim)
    lo, hi = stop[ends[2] : ends[3]], stop[ends[3] : ends[4]]
    MN = stop[ends[4] : ends[5]].reshape(rows, dim)
    G = stop[ends[5] : ends[5] + dim * dim].reshape(dim, dim)
    return H, g, CN, lo, hi, MN, G


def cascade_stop_size(ny, hard_rows, rows):
    """The size of :func:`cascade_levels`' ``stop`` for ``ny`` unknowns, ``hard_rows``
    hard inequalities and at most ``rows`` rows in a level."""
    return 2 * ny * ny + ny + hard_rows * ny + 2 * hard_rows + rows * ny
