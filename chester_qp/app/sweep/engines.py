"""Where a sweep's rollouts run: local processes or a Dask cluster, behind one interface.

An engine takes a picklable :class:`~chester_qp.app.sweep.jobs.Job`, runs
:func:`~chester_qp.app.sweep.jobs.run_job` on it in a worker, and hands back the
futures as they finish. The sweep and the tuner drive both engines with the same code:

- :class:`ProcessEngine`: a :class:`concurrent.futures.ProcessPoolExecutor` of
  ``workers`` processes (default: every core). Where the system has it, the workers
  are forked from a ``forkserver`` that has imported chester_qp and loaded its
  compiled kernels once (:mod:`~chester_qp.app.sweep.warm`), with one BLAS thread
  each (a worker is one core's share; the matrices of a step are small); elsewhere
  they are started with ``spawn``, fresh interpreters that import the parent's
  ``chester_qp`` (its ``sys.path``);
- :class:`DaskEngine`: a :class:`distributed.Client` of the scheduler at
  ``scheduler`` (``"tcp://host:8786"``: workers on other machines, each with
  chester_qp installed; a job carries its scenario file's text) or, without one, of
  a :class:`distributed.LocalCluster` of ``workers`` single-threaded processes that it
  starts and stops itself.

Workers load the compiled kernels from numba's disk cache (:mod:`chester_qp.jit`)
rather than compiling them, once the cache has been filled by a first run.

Start-up and scaling
--------------------
Starting a worker costs about what a 20 s skate rollout does (importing chester_qp,
loading the kernels): started with ``spawn``, every worker pays it before its first
rollout, all of them at once, competing for the cores with each other and with the
sweep's own process. The forkserver pays it once, and only for the first sweep of a
Python process: later sweeps fork from the same server.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from collections.abc import Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from multiprocessing import forkserver
from pathlib import Path
from typing import Any, Protocol

from ...errors import InvalidInputError, check_name
from .deps import require
from .jobs import Job, run_job

__all__ = ["ENGINES", "DaskEngine", "Engine", "ProcessEngine", "make_engine"]

#: The engines a sweep may name.
ENGINES = ("processes", "dask")


class Engine(Protocol):
    """What a sweep needs of an engine."""

    workers: int

    def submit(self, job: Job) -> Any:
        """Start ``job``; returns its future."""

    def finished(self, futures: Iterable[Any]) -> Iterator[Any]:
        """The futures, each as it finishes."""

    def result(self, future: Any) -> dict[str, Any]:
        """A finished future's row (raises what stopped the worker, if it died)."""

    def cancel(self, futures: Iterable[Any]) -> None:
        """Cancel futures not yet finished."""

    def close(self) -> None:
        """Stop the workers (and a cluster the engine started)."""


def _check_workers(workers: object) -> int:
    if workers is None:
        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be a whole number >= 1, got {workers!r}")
    return workers


def _package_root() -> str:
    """The folder holding the ``chester_qp`` package this process runs."""
    return str(Path(__file__).resolve().parents[3])


#: The environment the forkserver starts with, and so every worker forked from it: one
#: thread for each of the BLAS and OpenMP runtimes.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

_server_lock = threading.Lock()


def _worker_context() -> multiprocessing.context.BaseContext:
    """The ``forkserver`` context with its server running (started with
    :data:`WORKER_ENV` and :mod:`~chester_qp.app.sweep.warm` loaded), or ``spawn``
    where there is no forkserver."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    with _server_lock:
        # The server is this process's one (a no-op once running); it takes the
        # environment it starts with, which is this process's only meanwhile.
        context.set_forkserver_preload([f"{__package__}.warm"])
        saved = {key: os.environ.get(key) for key in WORKER_ENV}
        os.environ.update(WORKER_ENV)
        try:
            forkserver.ensure_running()
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
    return context


class ProcessEngine:
    """Rollouts in local worker processes.

    Parameters
    ----------
    workers
        How many processes; default: the cores this process may use.
    """

    def __init__(self, workers: int | None = None) -> None:
        self.workers = _check_workers(workers)
        context = _worker_context()
        self.start_method = context.get_start_method()
        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context)

    def submit(self, job: Job) -> Future:
        """Start ``job`` in a worker."""
        return self._pool.submit(run_job, job)

    def finished(self, futures: Iterable[Future]) -> Iterator[Future]:
        """The futures as they finish."""
        return futures_completed(list(futures))

    def result(self, future: Future) -> dict[str, Any]:
        """The row of a finished future."""
        return future.result()

    def cancel(self, futures: Iterable[Future]) -> None:
        """Cancel the futures not yet started."""
        for future in futures:
            future.cancel()

    def close(self) -> None:
        """Stop the workers; a rollout still running is abandoned."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class DaskEngine:
    """Rollouts on a Dask cluster.

    Parameters
    ----------
    workers
        Processes of the local cluster started when no ``scheduler`` is given
        (default: the cores this process may use); ignored with a scheduler.
    scheduler
        The address of a running scheduler (``"tcp://10.0.0.5:8786"``); its workers
        must have chester_qp installed (the same version, for the same numbers).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        distributed = require("distributed")
        self._cluster = None
        if scheduler is None:
            count = _check_workers(workers)
            # The workers import this process's chester_qp, wherever it is installed.
            path = os.pathsep.join([_package_root(), *sys.path[1:]])
            self._cluster = distributed.LocalCluster(
                n_workers=count,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                env={"PYTHONPATH": path},
            )
            self._client = distributed.Client(self._cluster)
        else:
            if not isinstance(scheduler, str) or not scheduler:
                raise InvalidInputError(
                    f"scheduler must be an address such as 'tcp://host:8786', got {scheduler!r}"
                )
            self._client = distributed.Client(scheduler)
        self._distributed = distributed
        self.workers = max(1, sum(self._client.nthreads().values()))

    def submit(self, job: Job) -> Any:
        """Start ``job`` on a worker (its key is the job's id: resubmitting a running
        job does not run it twice)."""
        return self._client.submit(run_job, job, key=f"rollout-{job.id}", pure=False)

    def finished(self, futures: Iterable[Any]) -> Iterator[Any]:
        """The futures as they finish."""
        return iter(self._distributed.as_completed(list(futures)))

    def result(self, future: Any) -> dict[str, Any]:
        """The row of a finished future."""
        return future.result()

    def cancel(self, futures: Iterable[Any]) -> None:
        """Cancel the futures not yet finished."""
        self._client.cancel(list(futures))

    def close(self) -> None:
        """Close the client, and the local cluster if this engine started it."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_engine(engine: str, workers: int | None = None, scheduler: str | None = None) -> Engine:
    """The engine called ``engine`` (one of :data:`ENGINES`)."""
    check_name("sweep engine", engine, ENGINES, show_all=True)
    if scheduler is not None and engine != "dask":
        raise InvalidInputError(
            f"a scheduler address is for engine='dask', not {engine!r}: give engine='dask'"
        )
    if engine == "dask":
        return DaskEngine(workers, scheduler)
    return ProcessEngine(workers)
