"""The local engine's workers: forked from a warm server, one BLAS thread each."""

import multiprocessing
import os

import pytest

from chester_qp.app.sweep import engines


@pytest.mark.skipif(
    "forkserver" not in multiprocessing.get_all_start_methods(),
    reason="this system has no forkserver: workers are spawned",
)
def test_workers_are_forked_with_one_blas_thread_and_the_parent_keeps_its_environment():
    before = {key: os.environ.get(key) for key in engines.WORKER_ENV}
    engine = engines.ProcessEngine(1)
    try:
        assert engine.start_method == "forkserver"
        seen = engine._pool.submit(os.getenv, "OPENBLAS_NUM_THREADS").result(timeout=600)
        assert seen == "1"
    finally:
        engine.close()
    assert {key: os.environ.get(key) for key in engines.WORKER_ENV} == before
