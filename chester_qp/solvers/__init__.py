r"""QP backends behind one call.

Every level of the controller solves

.. math:: \min_u \tfrac12 u^T H u + g^T u \quad \text{s.t.}\quad l \le C u \le h

with a dense, small :math:`H`, through a :class:`QPBackend`. DAQP, OSQP and ProxQP
are called directly (:mod:`.daqp`, :mod:`.osqp`, :mod:`.proxqp`; OSQP and ProxQP keep
their workspaces between steps and warm start from the previous solution); every
other backend goes through :mod:`qpsolvers` (:mod:`.qpsolvers_backend`).
:func:`make_backend` (:mod:`.registry`) picks the backend for a name. Tolerances are
tight enough that the hard constraints hold to 1e-9.
"""

from .backend import QPBackend
from .daqp import DaqpBackend
from .osqp import OsqpBackend
from .proxqp import ProxqpBackend
from .qpsolvers_backend import QpsolversBackend
from .registry import installed_solvers, make_backend

__all__ = [
    "DaqpBackend",
    "OsqpBackend",
    "ProxqpBackend",
    "QPBackend",
    "QpsolversBackend",
    "installed_solvers",
    "make_backend",
]
