"""Any backend :mod:`qpsolvers` knows, called through it."""

from __future__ import annotations

from typing import Any

import numpy as np
import qpsolvers

from .backend import QPBackend
from .osqp import OsqpBackend
from .proxqp import ProxqpBackend

__all__ = ["DEFAULT_SETTINGS", "RETRY_SETTINGS", "QpsolversBackend"]

#: Settings per backend name, used unless given: an iterative solver then agrees
#: with DAQP's exact active-set answer to about 1e-8 and constraints hold to about
#: 1e-10. OSQP has the settings of its native backend; ProxQP those of its native
#: backend that qpsolvers can pass on (its one-shot ``proxsuite.proxqp.dense.solve``
#: takes no ``eps_primal_inf`` or ``max_iter_in``), and qpsolvers does not polish its
#: answer: the native backend (``"proxqp"`` as a solver name) is the one to use.
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": OsqpBackend.default_settings,
    "proxqp": {
        key: ProxqpBackend.default_settings[key] for key in ("eps_abs", "eps_rel", "max_iter")
    },
    "clarabel": {"tol_feas": 1e-10, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "highs": {},
    "quadprog": {},
    "cvxopt": {},
}


#: Settings of a second attempt at a problem the backend failed: an ill-conditioned
#: level (curvature ε ~ 1e-9 along the directions only a damping reaches, next to
#: unit curvature elsewhere) may not reach the first attempt's tolerances (Clarabel:
#: "almost solved"); 100 times looser, the levels' optimal values still agree with an
#: exact solve to 1e-6.
RETRY_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-8},
    "proxqp": {"eps_abs": 1e-8},
    "clarabel": {"tol_feas": 1e-8, "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8},
}


class QpsolversBackend(QPBackend):
    """A backend of :mod:`qpsolvers`, by name.

    The two-sided constraints are passed as one-sided rows ``G u ≤ h`` (a row for
    each finite bound); a backend that only takes sparse matrices gets CSC ones.

    Parameters
    ----------
    name
        The backend's name in :mod:`qpsolvers` (one of
        ``qpsolvers.available_solvers``).
    **settings
        The backend's own settings, over its :data:`DEFAULT_SETTINGS`.
    """

    def __init__(self, name: str, **settings: Any) -> None:
        self.name = name
        self.settings = {**DEFAULT_SETTINGS.get(name, {}), **settings}
        self._sparse = None
        if name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers:
            import scipy.sparse

            self._sparse = scipy.sparse

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> np.ndarray | None:
        """The backend's minimiser through qpsolvers, or ``None`` (see
        :meth:`QPBackend.solve`); a problem it fails is asked once more with
        :data:`RETRY_SETTINGS`, where the backend has them."""
        G = h = None
        if C is not None and C.shape[0]:
            assert lower is not None and upper is not None  # constraint rows come with bounds
            finite_up = np.isfinite(upper)
            finite_lo = np.isfinite(lower)
            G = np.vstack([C[finite_up], -C[finite_lo]])
            h = np.concatenate([upper[finite_up], -lower[finite_lo]])
        if self._sparse is not None:  # this backend works on CSC matrices
            H = self._sparse.csc_matrix(H)
            G = None if G is None else self._sparse.csc_matrix(G)
        problem = qpsolvers.Problem(H, g, G, h)
        solution = qpsolvers.solve_problem(problem, solver=self.name, **self.settings)
        retry = RETRY_SETTINGS.get(self.name)
        if (not solution.found or solution.x is None) and retry is not None:
            settings = {**self.settings, **retry}
            solution = qpsolvers.solve_problem(problem, solver=self.name, **settings)
        if not solution.found or solution.x is None:
            return None
        return np.asarray(solution.x, dtype=float)
