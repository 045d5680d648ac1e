"""How chester_qp compiles its kernels: one decorator, one set of numba options.

Kernels are compiled without the GIL held and cached on disk, so a new process loads
them instead of compiling again (the skate's first step: about 35 s compiling on two
cores, 0.3 s loading). numba writes that cache

- into ``NUMBA_CACHE_DIR`` if it is set to a writable folder;
- else next to the package's modules (their ``__pycache__`` folders) if they are
  writable: an editable install, or one into the user's own site-packages;
- else into the user's cache folder (``~/.cache/numba``) if that is writable.

A **read-only install** (a system or container site-packages, a user without a
writable home) has none of these. Its kernels are then *loaded* from the package's own
``__pycache__`` folders, if the cache there was filled when the package was installed,
and compiled in memory for whatever it lacks (kernels of task types the fill did not
use, or a cache another numba version or another CPU filled); nothing is written. To
fill it, run a controller once as the user who installs, before the folder is made
read-only; for the skate's kernels::

    python -c "import chester_qp as cq; cq.load_scenario('skate').run(duration=0.05)"

Without a filled cache a read-only install still imports and runs, but every new
process compiles its kernels again, so its first step takes the whole compile time.
Setting ``NUMBA_CACHE_DIR`` to a writable folder instead makes every process after the
first load them from there.

Why this module reads numba's private names (``caching._CacheLocator``, the
locator list, a dispatcher's ``_cache``): numba's public knobs all need a folder
numba can write. ``NUMBA_CACHE_DIR`` (or ``numba.config.CACHE_DIR``) moves the cache
to another folder, and every locator, that one included, checks its folder by creating
a temporary file in it (``_CacheLocator.ensure_cache_path``, numba 0.68). So no public
setting loads a cache from a read-only folder: pointing ``NUMBA_CACHE_DIR`` at a
writable temporary folder when the package is read-only would work, but would compile
every kernel again in every new process (the first step about 35 s instead of 0.3 s),
since the cache filled at install time is not there.

**Freshness.** numba keys a cached kernel on its own source file only, but a kernel
compiles in the kernels it calls from other modules (the cascade's call compiles in
``kernels.hand_down``): after an edit of ``kernels.py`` alone, a caller's cache in
another file would still load the old code. So every locator of chester_qp's kernels
here stamps a cache with the contents of all the package's modules that define
kernels or intrinsics (the calls :mod:`~chester_qp.model.native` gives kernels are
compiled into them) (:func:`package_stamp`): an edit of any of them makes every kernel
compile again, once.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from numba import njit
from numba.core import caching

__all__ = ["kernel"]

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def _caching(name: str) -> Any:
    """A class of :mod:`numba.core.caching`, under its name or, as numba before 0.60
    named it, with a leading underscore."""
    return getattr(caching, name, None) or getattr(caching, "_" + name)


def package_stamp(root: str = _PACKAGE) -> bytes:
    """A digest of the contents of every module under ``root`` that defines kernels
    or intrinsics (by path, in order): what a kernel's cache is valid for, since a
    kernel compiles in the kernels and intrinsics it calls, wherever they are.
    Modules are read again only when their size or modification time changes."""
    files = sorted(Path(root).rglob("*.py"))
    stats = tuple((str(f), f.stat().st_mtime_ns, f.stat().st_size) for f in files)
    return _digest(root, stats)


@functools.lru_cache(maxsize=4)
def _digest(root: str, stats: tuple[tuple[str, int, int], ...]) -> bytes:
    digest = hashlib.sha256()
    for path, _, _ in stats:
        source = Path(path).read_bytes()
        # A module without kernels or intrinsics (compiled into the kernels that call
        # them, as model.native's calls of MuJoCo) changes no compiled code.
        if b"@kernel" in source or b"@intrinsic" in source:
            digest.update(str(Path(path).relative_to(root)).encode())
            digest.update(source)
    return digest.digest()


@functools.lru_cache(maxsize=1)
def _process_stamp() -> bytes:
    """:func:`package_stamp` of this package, once per process (every kernel's cache
    asks for it). A module edited while a process runs is compiled from what the
    process imported, under the stamp it started with: a later process sees a new
    stamp and compiles again."""
    return package_stamp()


class PackageStamp:
    """A locator mixin: a cache is fresh for the package's whole source
    (:func:`package_stamp`), not for its function's file alone, and only chester_qp's
    own functions are located (others keep numba's behaviour)."""

    def get_source_stamp(self) -> bytes:
        return _process_stamp()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        if not os.path.abspath(py_file).startswith(_PACKAGE):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


_USER_PROVIDED: Any = _caching("UserProvidedCacheLocator")
_IN_TREE: Any = _caching("InTreeCacheLocator")
_USER_WIDE: Any = _caching("UserWideCacheLocator")


class PackageUserProvidedLocator(PackageStamp, _USER_PROVIDED):
    """numba's ``NUMBA_CACHE_DIR`` locator, stamped with the package's source."""


class PackageInTreeLocator(PackageStamp, _IN_TREE):
    """numba's ``__pycache__`` locator, stamped with the package's source."""


class PackageUserWideLocator(PackageStamp, _USER_WIDE):
    """numba's user-wide locator (``~/.cache/numba``), stamped with the package's
    source."""


class ReadOnlyCacheLocator(
    PackageStamp, caching._SourceFileBackedLocatorMixin, caching._CacheLocator
):
    """numba's in-tree cache (the ``__pycache__`` folder beside the module, where
    numba's ``InTreeCacheLocator`` puts it) of chester_qp's own modules, accepted when
    it can be read but not written.

    numba's own locators all need a folder they can write; this one is tried after
    them, so it is only used where numba would otherwise have no cache at all. Its
    kernels load from the folder and never save to it (:func:`kernel` gives them a
    :class:`LoadOnlyCache`).
    """

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(os.path.dirname(py_file), "__pycache__")

    def get_cache_path(self) -> str:
        return self._cache_path

    def ensure_cache_path(self) -> None:
        if not os.access(self._cache_path, os.R_OK | os.X_OK):
            raise OSError(f"cannot read the kernel cache {self._cache_path}")


class LoadOnlyCache(caching.FunctionCache):
    """numba's per-function disk cache, for loading only: what is compiled is kept in
    memory, never saved (the folder is read-only)."""

    def save_overload(self, sig: Any, data: Any) -> None:
        pass


# The locators numba tries for a cached function, in order: chester_qp's own first
# (numba's three, stamped with the package's source), the read-only one last.
_LOCATORS = _caching("CacheImpl")._locator_classes
for _at, _locator in enumerate(
    (PackageUserProvidedLocator, PackageInTreeLocator, PackageUserWideLocator)
):
    if _locator not in _LOCATORS:
        _LOCATORS.insert(_at, _locator)
if ReadOnlyCacheLocator not in _LOCATORS:
    _LOCATORS.append(ReadOnlyCacheLocator)


def kernel(function: F) -> F:
    """``numba.njit(cache=True, nogil=True)``; in a read-only install, a cache that
    loads what install time compiled and saves nothing, or no disk cache at all."""
    dispatcher: Any
    try:
        dispatcher = njit(cache=True, nogil=True)(function)
    except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
        if "cache" not in str(error):
            raise
        dispatcher = njit(nogil=True)(function)
        return dispatcher
    locator = getattr(getattr(dispatcher._cache, "_impl", None), "locator", None)
    if isinstance(locator, ReadOnlyCacheLocator):
        dispatcher._cache = LoadOnlyCache(function)
    return dispatcher
