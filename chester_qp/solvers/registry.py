"""Backends by name: which are installed, and the backend for a name."""

from __future__ import annotations

from typing import Any

import qpsolvers

from ..errors import UnknownNameError
from .backend import QPBackend
from .daqp import DaqpBackend
from .osqp import OsqpBackend
from .proxqp import ProxqpBackend
from .qpsolvers_backend import QpsolversBackend

__all__ = ["NATIVE_BACKENDS", "installed_solvers", "make_backend"]

#: The backends called directly, by name; every other name goes through qpsolvers.
NATIVE_BACKENDS: dict[str, type[QPBackend]] = {
    "daqp": DaqpBackend,
    "osqp": OsqpBackend,
    "proxqp": ProxqpBackend,
}


def installed_solvers() -> list[str]:
    """Names of the QP backends that can be used here, sorted."""
    return sorted(set(qpsolvers.available_solvers))


def make_backend(name: str | QPBackend, **settings: Any) -> QPBackend:
    """The backend called ``name``.

    Parameters
    ----------
    name
        An installed backend's name (:func:`installed_solvers`), or a
        :class:`QPBackend` instance, which is returned as it is, so that a user's own
        backend can stand wherever a solver name can.
    **settings
        The backend's settings, over its defaults (ignored for an instance).

    Returns
    -------
    QPBackend
        A native backend (:data:`NATIVE_BACKENDS`) for DAQP, OSQP and ProxQP, a
        :class:`QpsolversBackend` for any other name.

    Raises
    ------
    UnknownNameError
        If no installed backend has that name; the message lists the installed ones.
    """
    if isinstance(name, QPBackend):
        return name
    installed = installed_solvers()
    if name not in installed:
        raise UnknownNameError("QP solver", name, installed, show_all=True)
    native = NATIVE_BACKENDS.get(name)
    return native(**settings) if native is not None else QpsolversBackend(name, **settings)
