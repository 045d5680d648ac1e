"""The kernel decorator: cached compiled functions, and a working kernel where numba
has nowhere to write its cache (a read-only install)."""

import numba
import pytest

from chester_qp import jit


def _add(a, b):
    return a + b


def test_a_kernel_is_compiled_and_cached():
    compiled = jit.kernel(_add)
    assert isinstance(compiled, numba.core.registry.CPUDispatcher)
    assert compiled(2.0, 3.0) == 5.0
    assert compiled._cache.__class__.__name__ == "FunctionCache"  # on disk


def test_without_a_cache_locator_the_kernel_still_compiles(monkeypatch):
    real = numba.njit

    def no_locator(*args, **options):
        if options.get("cache"):
            raise RuntimeError("cannot cache function '_add': no locator available for file 'x'")
        return real(*args, **options)

    monkeypatch.setattr(jit, "njit", no_locator)
    compiled = jit.kernel(_add)
    assert compiled(2.0, 3.0) == 5.0
    assert compiled._cache.__class__.__name__ == "NullCache"


def test_other_errors_are_not_swallowed(monkeypatch):
    def broken(*args, **options):
        raise RuntimeError("something else")

    monkeypatch.setattr(jit, "njit", broken)
    with pytest.raises(RuntimeError, match="something else"):
        jit.kernel(_add)
