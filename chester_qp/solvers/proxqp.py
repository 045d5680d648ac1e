r"""ProxQP (dense), called directly, with its workspace kept between calls.

ProxQP is a proximal augmented-Lagrangian method: it converges to a tolerance on the
KKT residuals, not to an exact active set as DAQP does. On the controller's levels
the Hessian's smallest eigenvalue is the level's damping (1e-6 by default), so a dual
residual of 1e-10 leaves the step up to 1e-4 from the exact minimiser; and tightening
the tolerance towards round-off makes ProxQP iterate for minutes. The backend
therefore

1. bounds ProxQP's iterations (:attr:`ProxqpBackend.default_settings`), so a step
   never runs for more than a fraction of a second;
2. asks ProxQP once more, for the closest feasible point, where it calls a level
   infeasible (the controller has checked that the constraints can hold);
3. solves the equality-constrained problem on the active set ProxQP's multipliers
   name (*polishing*, as OSQP does), and returns that point only if it satisfies the
   KKT conditions: the constraints to 1e-12 (relative), stationarity with multipliers
   of the right sign to :math:`10^{-11} \max(1, \|g\|_\infty)`. It is then the exact
   minimiser up to round-off, as DAQP's is;
4. otherwise returns ProxQP's own point if ProxQP converged, and ``None`` if it did
   not (the controller then tries its fallback solvers, or reports a
   :class:`~chester_qp.SolverError` naming ProxQP and the level).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from scipy.optimize import nnls

from .backend import QPBackend, finite_bounds

__all__ = ["ProxqpBackend"]

# Polishing: a constraint row holds if it is within PRIMAL_TOL * max(1, |bound|) of its
# bound; stationarity holds to STATIONARITY_TOL * max(1, |g|_inf); ProxQP's multiplier
# names a row active if it is above ACTIVE_TOL * max(1, |g|_inf); and the active set is
# corrected (violated rows in, rows with a multiplier of the wrong sign out) at most
# POLISH_ROUNDS times.
PRIMAL_TOL = 1e-12
STATIONARITY_TOL = 1e-11
ACTIVE_TOL = 1e-9
POLISH_ROUNDS = 5


class ProxqpBackend(QPBackend):
    """ProxQP (dense) with its workspace kept between calls, warm started from the
    previous result, its iterations bounded and its answer polished to the exact
    minimiser (see the module's description). A problem of another size gets a new
    workspace.

    Parameters
    ----------
    **settings
        Attributes of ProxQP's settings, over :attr:`default_settings`.

    Attributes
    ----------
    iterations : int
        ProxQP's iterations (inner, summed over its outer ones) in the last call: at
        most ``max_iter * max_iter_in``, that again for each time ProxQP was asked again.
    polished : bool
        Whether the last call's answer was the polished one.
    """

    name = "proxqp"
    #: Settings used unless given (and, those it can pass on, when ProxQP is called
    #: through qpsolvers). ``max_iter`` bounds ProxQP's outer iterations and
    #: ``max_iter_in`` the inner ones of each: at most 10 000 in all, about 0.3 s on
    #: Chester's levels on 2 cores (ProxQP's defaults, 10 000 × 1500, ran for 5
    #: minutes on a target 1e16 m away). Of 880 levels with joints on their limits and
    #: toe targets up to 1 km off, most need 10–20 iterations, the hardest 1592 (152
    #: outer), which within these bounds polishes to the same answer.
    #: ``eps_primal_inf``: ProxQP's default, 1e-4, calls about 1 % of such levels
    #: infeasible although they are not (their feasible set is thin along the damped
    #: directions); the retry then solves them, at twice the cost.
    default_settings: ClassVar[dict[str, Any]] = {
        "eps_abs": 1e-10,
        "eps_rel": 0.0,
        "eps_primal_inf": 1e-12,
        "max_iter": 200,
        "max_iter_in": 50,
    }

    #: ``eps_abs`` of the last attempt at a problem ProxQP failed.
    RETRY_EPS_ABS: ClassVar[float] = 1e-8

    def __init__(self, **settings: Any) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self._output = proxsuite.proxqp.QPSolverOutput
        self.settings = {**self.default_settings, **settings}
        self._qp: Any = None
        self.iterations = 0
        self.polished = False

    def solve(
        self,
        H: np.ndarray,
        g: np.ndarray,
        C: np.ndarray | None,
        lower: np.ndarray | None,
        upper: np.ndarray | None,
    ) -> np.ndarray | None:
        """The minimiser, polished from ProxQP's answer; ProxQP's own answer where
        polishing does not verify and ProxQP converged; otherwise ``None`` (see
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
        self.iterations = qp.results.info.iter
        u = self._answer(qp, H, g, C, lo, hi)
        if u is None and qp.results.info.status == self._output.PROXQP_PRIMAL_INFEASIBLE:
            # A level the controller has found feasible, which ProxQP calls infeasible
            # (its feasible set thin along the damped directions): asked once more for
            # the closest feasible point, which is the minimiser if the level is
            # feasible; polishing checks that it is.
            qp.settings.primal_infeasibility_solving = True
            try:
                qp.solve()
            finally:
                qp.settings.primal_infeasibility_solving = False
            self.iterations += qp.results.info.iter
            u = self._answer(qp, H, g, C, lo, hi)
        if u is None:
            # An ill-conditioned level (curvature ε ~ 1e-9 along damped directions) may
            # not reach 1e-10: asked once more at 1e-8 (polishing then restores the
            # exact minimiser where it verifies).
            eps = qp.settings.eps_abs
            qp.settings.eps_abs = max(self.RETRY_EPS_ABS, eps)
            try:
                qp.solve()
            finally:
                qp.settings.eps_abs = eps
            self.iterations += qp.results.info.iter
            u = self._answer(qp, H, g, C, lo, hi)
        return u

    def _answer(self, qp: Any, H, g, C, lo, hi) -> np.ndarray | None:
        """The polished point if it verifies, else ProxQP's if it converged, else
        ``None``."""
        x, z = np.array(qp.results.x), np.array(qp.results.z)
        self.polished = False
        if np.isfinite(x).all() and np.isfinite(z).all():
            u = polish(H, g, C, lo, hi, z)
            if u is not None:
                self.polished = True
                return u
        if qp.results.info.status != self._output.PROXQP_SOLVED:
            return None
        return x


def polish(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, z: np.ndarray
) -> np.ndarray | None:
    """The minimiser of ``½ uᵀHu + gᵀu`` on the constraint rows ``z`` names active
    (``z > 0``: at ``hi``, ``z < 0``: at ``lo``), if it satisfies the KKT conditions
    of ``lo ≤ C u ≤ hi``; else ``None``.

    A feasible point that is stationary with multipliers of the right sign on the rows
    at their bounds is the minimiser (``H`` is positive definite); the test is made to
    round-off (:data:`PRIMAL_TOL`, :data:`STATIONARITY_TOL`). The rows may be
    linearly dependent (several joints on their limits at once): the equality-
    constrained problem is solved in the least-squares sense (which is also the more
    accurate where the rows are nearly dependent), and the multipliers are checked by
    non-negative least squares, which any valid set of them satisfies.
    """
    n = g.size
    scale = max(1.0, float(np.abs(g).max(initial=0.0)))
    at_upper = z > ACTIVE_TOL * scale
    at_lower = z < -ACTIVE_TOL * scale
    tol_hi = PRIMAL_TOL * np.maximum(1.0, np.abs(hi))
    tol_lo = PRIMAL_TOL * np.maximum(1.0, np.abs(lo))
    for _ in range(POLISH_ROUNDS):
        upper_rows, lower_rows = np.flatnonzero(at_upper), np.flatnonzero(at_lower)
        A = C[np.concatenate([upper_rows, lower_rows])]
        k = A.shape[0]
        kkt = np.zeros((n + k, n + k))
        kkt[:n, :n] = H
        kkt[:n, n:] = A.T
        kkt[n:, :n] = A
        rhs = np.concatenate([-g, hi[upper_rows], lo[lower_rows]])
        solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
        u, nu = solution[:n], solution[n:]
        Cu = C @ u
        over, under = Cu - hi > tol_hi, lo - Cu > tol_lo
        if over.any() or under.any():  # a row left out was needed
            at_upper |= over
            at_lower |= under
            continue
        # H u + g + Aᵀν = 0 wants ν ≥ 0 at hi, ν ≤ 0 at lo: with the wrong signs cut
        # to zero, does stationarity still hold?
        signed = np.concatenate([nu[: upper_rows.size], -nu[upper_rows.size :]])
        gradient = H @ u + g
        if _stationary(gradient + A.T @ np.where(signed > 0.0, nu, 0.0), scale):
            return u
        # Dependent rows: some other multipliers of the right signs may do.
        rows = np.hstack([C[Cu >= hi - tol_hi].T, -C[Cu <= lo + tol_lo].T])
        if rows.shape[1] and _stationary(gradient + rows @ nnls(rows, -gradient)[0], scale):
            return u
        # A row taken in that pulls the point onto its bound: let it go.
        wrong = signed < 0.0
        if not wrong.any():
            return None
        at_upper[upper_rows[wrong[: upper_rows.size]]] = False
        at_lower[lower_rows[wrong[upper_rows.size :]]] = False
    return None


def _stationary(residual: np.ndarray, scale: float) -> bool:
    return bool(np.abs(residual).max(initial=0.0) <= STATIONARITY_TOL * scale)
