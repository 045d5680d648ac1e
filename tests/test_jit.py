"""The kernel decorator: cached compiled functions, and a working kernel where numba
has nowhere to write its cache (a read-only install)."""

import numba
import numpy as np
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


def _write(root, name, text):
    path = root / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_the_cache_stamp_follows_every_module_that_defines_kernels(tmp_path):
    # A kernel compiles in the kernels it calls from other modules: a change to any
    # module with kernels must make every cache stale, a change to one without none.
    _write(tmp_path, "kernels.py", "@kernel\ndef f(x):\n    return x\n")
    caller = _write(tmp_path, "tasks/point.py", "@kernel\ndef g(x):\n    return f(x)\n")
    plain = _write(tmp_path, "app/cli.py", "def main():\n    pass\n")
    root = str(tmp_path) + "/"
    first = jit.package_stamp(root)
    assert jit.package_stamp(root) == first
    plain.write_text("def main():\n    print('changed')\n")
    assert jit.package_stamp(root) == first
    _write(tmp_path, "kernels.py", "@kernel\ndef f(x):\n    return 2 * x\n")
    second = jit.package_stamp(root)
    assert second != first
    caller.write_text("@kernel\ndef g(x):\n    return f(x) + 1\n")
    third = jit.package_stamp(root)
    assert third not in (first, second)
    # An intrinsic is compiled into the kernels that call it: a module of intrinsics
    # only (model.native's calls of MuJoCo) is followed too.
    calls = _write(tmp_path, "model/native.py", "@intrinsic\ndef h(typingctx, x):\n    pass\n")
    fourth = jit.package_stamp(root)
    assert fourth not in (first, second, third)
    calls.write_text("@intrinsic\ndef h(typingctx, x):\n    return None\n")
    assert jit.package_stamp(root) not in (first, second, third, fourth)


def test_the_package_kernels_are_cached_under_the_package_stamp():
    from chester_qp import kernels

    kernels.squares_finite(np.ones(2))  # compiled or loaded: its cache is set up
    locator = kernels.squares_finite._cache._impl.locator
    assert isinstance(locator, jit.PackageStamp)
    assert locator.get_source_stamp() == jit.package_stamp()  # the package as it is now
