r"""QP backends behind one call.

Every level of the controller solves

.. math:: \min_u \tfrac12 u^T H u + g^T u \quad \text{s.t.}\quad l \le C u \le h

with a dense, small :math:`H`. DAQP is called directly (it takes two-sided
constraints as they are, with no conversion); OSQP and ProxQP are called directly
too, keeping their workspaces between steps and warm starting from the previous
solution; every other backend goes through :mod:`qpsolvers`. Tolerances are tight
enough that the hard constraints hold to 1e-9.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
import qpsolvers

from ..errors import UnknownNameError
from ..kernels import clamp_bounds

__all__ = [
    "DaqpBackend",
    "OsqpBackend",
    "ProxqpBackend",
    "QPBackend",
    "QpsolversBackend",
    "installed_solvers",
    "make_backend",
]

_BIG = 1e30

# Tolerances per backend, so that an iterative solver agrees with DAQP's exact
# active-set answer to about 1e-8 and constraints hold to about 1e-10.
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    # OSQP 1.1 prints a line to stdout on every polish that finds no active set,
    # whatever its verbosity; its tolerance alone keeps it within 1e-8 of DAQP here.
    "osqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "polishing": False, "max_iter": 50000},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "clarabel": {"tol_feas": 1e-10, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "highs": {},
    "quadprog": {},
    "cvxopt": {},
}


def installed_solvers() -> list[str]:
    """Names of the QP backends that can be used here."""
    return sorted(set(qpsolvers.available_solvers))


class QPBackend:
    """A QP backend. Subclasses implement :meth:`solve`."""

    name = "backend"

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
        warm_start: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """Minimiser of the problem, or ``None`` if the backend found none.

        A backend may keep a workspace from one call to the next; a controller gives
        every priority level a backend of its own, so each level reuses its own
        workspace from the step before.
        """
        raise NotImplementedError


def _bounds(g: np.ndarray, C, lower, upper) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``C`` (possibly with no rows) and its bounds clamped to ±1e30."""
    if C is None or C.shape[0] == 0:
        return np.zeros((0, g.size)), np.zeros(0), np.zeros(0)
    lo, hi = np.empty(lower.size), np.empty(upper.size)
    clamp_bounds(lower, upper, _BIG, lo, hi)
    return C, lo, hi


class DaqpBackend(QPBackend):
    """DAQP, a dual active-set solver: exact on small dense problems, and fast."""

    name = "daqp"

    def __init__(self, **settings: Any) -> None:
        import daqp

        self._solve = daqp.solve
        self.settings = {"primal_tol": 1e-10, **settings}
        # DAQP can call a degenerate problem (many constraints active at one point)
        # infeasible at a very tight primal tolerance; it is then asked once more with
        # a looser one.
        self._retry = {**self.settings, "primal_tol": max(1e-7, self.settings["primal_tol"])}
        self._sense_cache: dict[int, np.ndarray] = {}

    def solve(self, H, g, C, lower, upper, warm_start=None):
        """DAQP's minimiser, or ``None`` (see :meth:`QPBackend.solve`)."""
        C_, lo, hi = _bounds(g, C, lower, upper)
        m = C_.shape[0]
        sense = self._sense_cache.get(m)
        if sense is None:
            sense = self._sense_cache[m] = np.zeros(m, dtype=ctypes.c_int)
        H, C_ = np.ascontiguousarray(H), np.ascontiguousarray(C_)
        x, _, exitflag, _ = self._solve(H, g, C_, hi, lo, sense, **self.settings)
        if exitflag == -1:
            x, _, exitflag, _ = self._solve(H, g, C_, hi, lo, sense, **self._retry)
        return x if exitflag > 0 else None


class QpsolversBackend(QPBackend):
    """Any backend :mod:`qpsolvers` knows, by name."""

    def __init__(self, name: str, **settings: Any) -> None:
        self.name = name
        self.settings = {**DEFAULT_SETTINGS.get(name, {}), **settings}
        self._sparse = None
        if name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers:
            import scipy.sparse

            self._sparse = scipy.sparse

    def solve(self, H, g, C, lower, upper, warm_start=None):
        """The backend's minimiser through qpsolvers, or ``None`` (see
        :meth:`QPBackend.solve`); ``warm_start`` is passed on as ``initvals``."""
        G = h = None
        if C is not None and C.shape[0]:
            finite_up = np.isfinite(upper)
            finite_lo = np.isfinite(lower)
            G = np.vstack([C[finite_up], -C[finite_lo]])
            h = np.concatenate([upper[finite_up], -lower[finite_lo]])
        if self._sparse is not None:  # this backend works on CSC matrices
            H = self._sparse.csc_matrix(H)
            G = None if G is None else self._sparse.csc_matrix(G)
        problem = qpsolvers.Problem(H, g, G, h)
        solution = qpsolvers.solve_problem(
            problem, solver=self.name, initvals=warm_start, **self.settings
        )
        if not solution.found or solution.x is None:
            return None
        return np.asarray(solution.x, dtype=float)


class OsqpBackend(QPBackend):
    """OSQP with its workspace kept between calls.

    The matrices are dense, so their sparsity pattern is the full one and never
    changes: a step updates the workspace's values (``update``) and solves from the
    previous solution instead of setting OSQP up again.
    """

    name = "osqp"

    def __init__(self, **settings: Any) -> None:
        import osqp
        import scipy.sparse as sparse

        self._osqp, self._sparse = osqp, sparse
        self.settings = {**DEFAULT_SETTINGS["osqp"], "verbose": False, **settings}
        self._workspace: tuple | None = None

    def _setup(self, H, g, C, lo, hi):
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

    def solve(self, H, g, C, lower, upper, warm_start=None):
        """OSQP's minimiser from the kept workspace, or ``None`` (see
        :meth:`QPBackend.solve`)."""
        C, lo, hi = _bounds(g, C, lower, upper)
        workspace = self._workspace
        if workspace is None or workspace[1] != g.size or workspace[2] != C.shape[0]:
            workspace = self._workspace = self._setup(H, g, C, lo, hi)
        else:
            solver, _, _, (rows, cols) = workspace
            solver.update(q=g, l=lo, u=hi, Px=H[rows, cols], Ax=C.T.ravel())
        solver = workspace[0]
        if warm_start is not None and warm_start.shape == g.shape:
            solver.warm_start(x=warm_start)
        result = solver.solve(raise_error=False)
        if result.info.status_val != self._osqp.SolverStatus.OSQP_SOLVED:
            return None
        return np.array(result.x)


class ProxqpBackend(QPBackend):
    """ProxQP (dense) with its workspace kept between calls, warm started from the
    previous result."""

    name = "proxqp"

    def __init__(self, **settings: Any) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.settings = {**DEFAULT_SETTINGS["proxqp"], **settings}
        self._qp: Any = None

    def solve(self, H, g, C, lower, upper, warm_start=None):
        """ProxQP's minimiser from the kept workspace, or ``None`` (see
        :meth:`QPBackend.solve`)."""
        C, lo, hi = _bounds(g, C, lower, upper)
        n, m = g.size, C.shape[0]
        qp = self._qp
        if qp is None or qp.model.dim != n or qp.model.n_in != m:
            qp = self._qp = self._proxqp.dense.QP(n, 0, m)
            for name, value in self.settings.items():
                setattr(qp.settings, name, value)
            qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(H, g, None, None, C, lo, hi)
        else:
            qp.update(H, g, None, None, C, lo, hi)
        qp.solve()
        if qp.results.info.status != self._proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return np.array(qp.results.x)


_NATIVE: dict[str, type[QPBackend]] = {
    "daqp": DaqpBackend,
    "osqp": OsqpBackend,
    "proxqp": ProxqpBackend,
}


def make_backend(name: str | QPBackend, **settings: Any) -> QPBackend:
    """The backend called ``name``; :class:`UnknownNameError` lists the installed ones.

    A :class:`QPBackend` instance is returned as it is, so a user's own backend can
    stand wherever a solver name can.
    """
    if isinstance(name, QPBackend):
        return name
    installed = installed_solvers()
    if name not in installed:
        raise UnknownNameError("QP solver", name, installed, show_all=True)
    native = _NATIVE.get(name)
    return native(**settings) if native is not None else QpsolversBackend(name, **settings)
