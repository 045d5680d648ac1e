"""ProxQP (dense), called directly, with its workspace kept between calls."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .backend import QPBackend, finite_bounds

__all__ = ["ProxqpBackend"]


class ProxqpBackend(QPBackend):
    """ProxQP (dense) with its workspace kept between calls, warm started from the
    previous result. A problem of another size gets a new workspace.

    Parameters
    ----------
    **settings
        Attributes of ProxQP's settings, over :attr:`default_settings`.
    """

    name = "proxqp"
    #: Settings used unless given (also when ProxQP is called through qpsolvers):
    #: within about 1e-8 of DAQP's exact answer.
    default_settings: ClassVar[dict[str, Any]] = {"eps_abs": 1e-10, "eps_rel": 0.0}

    def __init__(self, **settings: Any) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.settings = {**self.default_settings, **settings}
        self._qp: Any = None

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> np.ndarray | None:
        """ProxQP's minimiser from the kept workspace, or ``None`` (see
        :meth:`QPBackend.solve`)."""
        C, lo, hi = finite_bounds(g.size, C, lower, upper)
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
