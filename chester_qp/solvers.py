r"""QP backends behind one call.

Every level of the controller solves

.. math:: \min_u \tfrac12 u^T H u + g^T u \quad \text{s.t.}\quad l \le C u \le h

with a dense, small :math:`H`. DAQP is called directly (it takes two-sided
constraints as they are, with no conversion); every other backend goes through
:mod:`qpsolvers`, with tolerances tight enough that the hard constraints hold to
1e-9.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
import qpsolvers

from .errors import UnknownNameError

__all__ = ["DaqpBackend", "QPBackend", "QpsolversBackend", "installed_solvers", "make_backend"]

_BIG = 1e30

# Tolerances per backend, so that an iterative solver agrees with DAQP's exact
# active-set answer to about 1e-8 and constraints hold to about 1e-10.
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "polishing": True, "max_iter": 20000},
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
        """Minimiser of the problem, or ``None`` if the backend found none."""
        raise NotImplementedError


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
        if C is None or C.shape[0] == 0:
            C_, lo, hi = np.zeros((0, g.size)), np.zeros(0), np.zeros(0)
        else:
            C_, lo, hi = C, np.maximum(lower, -_BIG), np.minimum(upper, _BIG)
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

    def solve(self, H, g, C, lower, upper, warm_start=None):
        G = h = None
        if C is not None and C.shape[0]:
            finite_up = np.isfinite(upper)
            finite_lo = np.isfinite(lower)
            G = np.vstack([C[finite_up], -C[finite_lo]])
            h = np.concatenate([upper[finite_up], -lower[finite_lo]])
        problem = qpsolvers.Problem(H, g, G, h)
        solution = qpsolvers.solve_problem(
            problem, solver=self.name, initvals=warm_start, **self.settings
        )
        if not solution.found or solution.x is None:
            return None
        return np.asarray(solution.x, dtype=float)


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
    if name == "daqp":
        return DaqpBackend(**settings)
    return QpsolversBackend(name, **settings)
