r"""The interface every QP backend implements, and the bound clamping they share.

A backend minimises

.. math:: \tfrac12 u^T H u + g^T u \quad \text{s.t.}\quad l \le C u \le h

with a dense, small, positive definite :math:`H`; a bound may be infinite.
"""

from __future__ import annotations

import numpy as np

from ..kernels import clamp_bounds

__all__ = ["BOUND_LIMIT", "QPBackend", "finite_bounds"]

#: The magnitude that infinite bounds are clamped to by :func:`finite_bounds`.
BOUND_LIMIT = 1e30


class QPBackend:
    """A QP backend: subclasses set :attr:`name` and implement :meth:`solve`.

    An instance can stand wherever a solver name can (``solver`` and
    ``fallback_solvers`` of a controller).
    """

    #: The name failures are reported under.
    name = "backend"
    #: Whether the backend's answer is the exact minimiser, to round-off (an
    #: active-set solver on a dense problem: DAQP, as chester_qp calls it). The cascade
    #: then solves a QP itself first, by the compiled dual active-set method of
    #: :mod:`chester_qp.control.active_set` (the unconstrained minimiser when it meets
    #: every bound, one Cholesky factorisation; else a few more small solves), and
    #: keeps that answer when it passes its KKT check: the QP is strictly convex, so
    #: that point is its unique minimiser, the backend's answer too. The backend is
    #: called only for a QP that method reports it could not solve. A backend that
    #: stops at a looser tolerance (OSQP, ProxQP, ...) leaves this ``False``: it is
    #: given every QP, so its answers are its own.
    exact = False

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> np.ndarray | None:
        """The minimiser of ``½ uᵀHu + gᵀu`` subject to ``lower ≤ C u ≤ upper``.

        A backend may keep a workspace from one call to the next; a controller gives
        every priority level a backend of its own, so each level reuses its own
        workspace from the step before.

        Parameters
        ----------
        H
            Hessian, ``(n, n)``, symmetric positive definite.
        g
            Linear term, ``(n,)``.
        C
            Constraint rows, ``(m, n)``; ``None`` (or no rows) for an unconstrained
            problem.
        lower, upper
            Bounds of ``C u``, ``(m,)``; entries may be ``-inf`` / ``inf``. ``None``
            when ``C`` is.

        Returns
        -------
        numpy.ndarray or None
            The minimiser ``u``, ``(n,)``, or ``None`` if the backend found none.
        """
        raise NotImplementedError


def finite_bounds(
    n: int, C: np.ndarray | None, lower: np.ndarray | None, upper: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constraints in the form a backend that takes two-sided finite bounds expects.

    Parameters
    ----------
    n
        Number of unknowns.
    C, lower, upper
        As for :meth:`QPBackend.solve`.

    Returns
    -------
    C, lo, hi : numpy.ndarray
        ``C`` itself (``(0, n)`` zeros when there are no constraints) and new arrays
        ``lo = max(lower, -BOUND_LIMIT)``, ``hi = min(upper, BOUND_LIMIT)``: infinite
        bounds become ±1e30 (a NaN bound stays NaN, for the backend to refuse).
    """
    if C is None or C.shape[0] == 0:
        return np.zeros((0, n)), np.zeros(0), np.zeros(0)
    assert lower is not None and upper is not None  # constraint rows come with bounds
    lo, hi = np.empty(lower.size), np.empty(upper.size)
    clamp_bounds(lower, upper, BOUND_LIMIT, lo, hi)
    return C, lo, hi
