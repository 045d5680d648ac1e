"""How chester_qp compiles its kernels: one decorator, one set of numba options.

Kernels are compiled without the GIL held and cached on disk, so a new process loads
them instead of compiling again. An install whose package folder cannot be written
(and no writable numba cache folder, ``NUMBA_CACHE_DIR``, either) still imports: its
kernels then compile in every new process.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit

__all__ = ["kernel"]

F = TypeVar("F", bound=Callable[..., Any])


def kernel(function: F) -> F:
    """``numba.njit(cache=True, nogil=True)``, without the disk cache where numba has
    nowhere to write it."""
    try:
        return njit(cache=True, nogil=True)(function)
    except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
        if "cache" not in str(error):
            raise
        return njit(nogil=True)(function)
