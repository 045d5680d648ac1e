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
    #: Settings used unless given: constraints hold to 1e-10.
    default_settings: ClassVar[dict[str, Any]] = {"primal_tol": 1e-10}

    def __init__(self, **settings: Any) -> None:
        import daqp

        self._solve = daqp.solve
        self.settings = {**self.default_settings, **settings}
        # DAQP can call a degenerate problem (many constraints active at one point)
        # infeasible at a very tight primal tolerance; it is then asked once more with
        # a looser one.
        self._retry = {**self.settings, "primal_tol": max(1e-7, self.settings["primal_tol"])}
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
        least 1e-7.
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
        return x if exitflag > 0 else None
