r"""The weighted QP of a step in one compiled call.

:class:`~chester_qp.control.hierarchy.CompiledWeighted` solves the weighted mode's one
QP through :func:`weighted_qp` for a stack without inequality rows or curvature floors
whose hard inequalities are kept from step to step (the joint limits): the normal
equations and the compiled dual active-set method, the two kernels
:func:`~chester_qp.control.hierarchy.solve_weighted_rows` calls one after the other,
in one call.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel
from ..kernels import normal_equations
from .active_set import warm_dense_qp

__all__ = ["weighted_qp"]


@kernel
def weighted_qp(M, b, row_weights, damping, C, lower, upper, working, H, g, y):
    r"""The weighted QP :math:`\min_y \tfrac12 \|W (M y - b)\|^2 + \tfrac12
    \varepsilon \|y\|^2` s.t. :math:`l \le C y \le h`, by the compiled dual
    active-set method started from ``working``.

    ``H`` and ``g`` receive the cost :math:`H = M^T W^2 M + \varepsilon I`,
    :math:`g = -M^T W^2 b` (:func:`~chester_qp.kernels.normal_equations`, with
    ``damping`` :math:`\varepsilon` and ``row_weights`` the diagonal of :math:`W`),
    ``y`` the minimiser, and ``working`` the sides the rows are held at in the answer
    (:func:`~chester_qp.control.active_set.warm_dense_qp`). Returns that method's
    status: ``>= 0`` when ``y`` is the minimiser, ``< 0`` when the QP is left to a
    backend (``H`` and ``g`` are then its cost, and ``working`` is all 0).
    """
    normal_equations(M, b, row_weights, damping, H, g)
    return warm_dense_qp(H, g, C, lower, upper, 0, y, np.zeros(0), working)
