"""The long run of the reliability goals: 100 000 skate steps (about 17 minutes of
skating) in hqp keep the locks and the coupling exact and the memory flat. Marked slow
(about a minute): run it with ``pytest -m slow``."""

import importlib

import pytest


@pytest.mark.slow
def test_100k_skate_steps_keep_the_equalities_and_the_memory_flat():
    long_run = importlib.import_module("benchmarks.long_run")
    result = long_run.run(
        steps=100_000, every=10_000, mode="hqp", solver="daqp", trace=False, echo=False
    )
    ok, verdict = result.verdict()
    # The verdict's bounds: lock drift 0, coupling error <= 1e-9, no limit passed,
    # RSS growth <= 4 MiB after the first checkpoint.
    assert ok, verdict
