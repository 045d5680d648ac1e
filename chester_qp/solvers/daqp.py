"""DAQP, called directly: it takes two-sided constraints as they are."""

from __future__ import annotations

import ctypes
from typing import Any, ClassVar

import numpy as np

from .backend import QPBackend, finite_bounds

__all__ = ["DaqpBackend"]


class DaqpBackend(QPBackend):
    """DAQP, a dual active-set solver: exact on small dense problems, and fast.

    Parameters
    ----------
    **settings
        DAQP settings (``primal_tol``, ``dual_tol``, ``iter_limit``, ...), over
        :attr:`default_settings`.
    """

    name = "daqp"
    exact = True
    #: Settings used unless given: constraints hold to 1e-10.
    default_settings: ClassVar[dict[str, Any]] = {"primal_tol": 1e-10}
    #: ρ of the proximal attempt on a problem DAQP failed.
    PROXIMAL_WEIGHT: ClassVar[float] = 1e-6

    def __init__(self, **settings: Any) -> None:
        import daqp

        self._solve = daqp.solve
        self.settings = {**self.default_settings, **settings}
        # DAQP can call a degenerate problem (many constraints active at one point)
        # infeasible at a very tight primal tolerance; it is then asked once more with
        # a looser one.
        self._retry = {**self.settings, "primal_tol": max(1e-7, self.settings["primal_tol"])}
        # With an ill-conditioned H (curvature ε ~ 1e-9 along directions only a damping
        # reaches, next to unit curvature elsewhere) its dual active set can call a
        # feasible problem whose optimum is a vertex infeasible at any primal tolerance;
        # its proximal mode (iterations on H + ρI, exact once the active set is found)
        # solves it. Only a failed problem is asked this way, so solved ones are
        # unchanged.
        self._proximal = {**self.settings, "eps_prox": self.PROXIMAL_WEIGHT}
        self._sense_cache: dict[int, np.ndarray] = {}

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> np.ndarray | None:
        """DAQP's minimiser, or ``None`` (see :meth:`QPBackend.solve`).

        A problem DAQP calls infeasible is solved once more with ``primal_tol`` at
        least 1e-7, and a problem still failed once more in DAQP's proximal mode
        (``eps_prox``, :attr:`PROXIMAL_WEIGHT`), which an ill-conditioned ``H`` needs.
        """
        C_, lo, hi = finite_bounds(g.size, C, lower, upper)
        m = C_.shape[0]
        sense = self._sense_cache.get(m)
        if sense is None:
            sense = self._sense_cache[m] = np.zeros(m, dtype=ctypes.c_int)
        H, C_ = np.ascontiguousarray(H), np.ascontiguousarray(C_)
        x, _, exitflag, _ = self._solve(H, g, C_, hi, lo, sense, **self.settings)
        if exitflag == -1:
            x, _, exitflag, _ = self._solve(H, g, C_, hi, lo, sense, **self._retry)
        if exitflag <= 0:
            x, _, exitflag, _ = self._solve(H, g, C_, hi, lo, sense, **self._proximal)
        return x if exitflag > 0 else None
