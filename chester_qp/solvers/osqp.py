"""OSQP, called directly, with its workspace kept between calls."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .backend import QPBackend, finite_bounds

__all__ = ["OsqpBackend"]


class OsqpBackend(QPBackend):
    """OSQP with its workspace kept between calls.

    The matrices are dense, so their sparsity pattern is the full one and never
    changes: a call updates the workspace's values (``update``) and OSQP starts from
    its previous solution instead of being set up again. A problem of another size
    gets a new workspace.

    Parameters
    ----------
    **settings
        OSQP settings, over :attr:`default_settings` and ``verbose=False``.
    """

    name = "osqp"
    #: Settings used unless given (also when OSQP is called through qpsolvers): within
    #: about 1e-8 of DAQP's exact answer. Polishing is off because OSQP 1.1 prints a
    #: line to stdout on every polish that finds no active set, whatever its verbosity;
    #: the tolerance alone gives that accuracy here.
    default_settings: ClassVar[dict[str, Any]] = {
        "eps_abs": 1e-10,
        "eps_rel": 0.0,
        "polishing": False,
        "max_iter": 50000,
    }

    #: ``eps_abs`` of the second attempt at a problem OSQP failed.
    RETRY_EPS_ABS: ClassVar[float] = 1e-8

    def __init__(self, **settings: Any) -> None:
        import osqp
        import scipy.sparse as sparse

        self._osqp, self._sparse = osqp, sparse
        self.settings = {**self.default_settings, "verbose": False, **settings}
        self._workspace: tuple | None = None

    def _setup(self, H, g, C, lo, hi):
        """A new OSQP workspace, its sizes, and the entries of ``H`` it holds."""
        n, m = g.size, C.shape[0]
        # Upper triangle of H, column by column (CSC); all of C, column by column.
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))
        rows, cols = rows[order], cols[order]
        P = self._sparse.csc_matrix(
            (H[rows, cols], rows, np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])),
            shape=(n, n),
        )
        A = self._sparse.csc_matrix(
            (C.T.ravel(), np.tile(np.arange(m), n), m * np.arange(n + 1)), shape=(m, n)
        )
        solver = self._osqp.OSQP()
        solver.setup(P=P, q=g, A=A, l=lo, u=hi, **self.settings)
        return solver, n, m, (rows, cols)

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> np.ndarray | None:
        """OSQP's minimiser from the kept workspace, or ``None`` (see
        :meth:`QPBackend.solve`); a problem it fails is asked once more at
        ``eps_abs`` :attr:`RETRY_EPS_ABS`."""
        C, lo, hi = finite_bounds(g.size, C, lower, upper)
        workspace = self._workspace
        if workspace is None or workspace[1] != g.size or workspace[2] != C.shape[0]:
            workspace = self._workspace = self._setup(H, g, C, lo, hi)
        else:
            solver, _, _, (rows, cols) = workspace
            solver.update(q=g, l=lo, u=hi, Px=H[rows, cols], Ax=C.T.ravel())
        solver = workspace[0]
        result = solver.solve(raise_error=False)
        solved = self._osqp.SolverStatus.OSQP_SOLVED
        if result.info.status_val != solved:
            # An ill-conditioned level (curvature ε ~ 1e-9 along damped directions) may
            # not reach 1e-10 within the iterations: asked once more, from where it
            # stopped, at 1e-8 (its optimal value then still within 1e-6 of an exact
            # solve's).
            eps = self.settings["eps_abs"]
            solver.update_settings(eps_abs=max(self.RETRY_EPS_ABS, eps))
            try:
                result = solver.solve(raise_error=False)
            finally:
                solver.update_settings(eps_abs=eps)
        if result.info.status_val != solved:
            return None
        return np.array(result.x)
