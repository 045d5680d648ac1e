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
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import forkserver
from pathlib import Path
from typing import Any, Protocol

from ...errors import InvalidInputError, check_name
from .deps import require
from .jobs import Job, failed_row, run_job

__all__ = ["DEATHS_ALLOWED", "ENGINES", "DaskEngine", "Engine", "ProcessEngine", "make_engine"]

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


#: Where a worker process notes each job it starts (set in every worker).
_starts: Any = None


def _note_starts(queue: Any) -> None:
    """A worker's initializer: keep the queue it notes the jobs it starts on."""
    global _starts
    _starts = queue


def _run_noted(target: Callable[[Job], dict[str, Any]], job: Job) -> dict[str, Any]:
    """Note ``(job id, this process's pid)`` for the engine, then run ``target(job)``."""
    if _starts is not None:
        _starts.put((job.id, os.getpid()))
    return target(job)


def _death(exitcode: int | None) -> str:
    """How a worker process stopped, from its exit code."""
    if exitcode is None:
        return "stopped"
    if exitcode is not None and exitcode < 0:
        try:
            return f"was killed by signal {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"was killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


#: How many times a rollout may be running in a worker that dies, with no telling
#: which rollout stopped it, before it is a failed row.
DEATHS_ALLOWED = 2


class ProcessEngine:
    """Rollouts in local worker processes.

    The engine keeps its own queue and gives the pool one job per worker at a time,
    so that it knows which jobs a pool was running. A worker that dies (killed
    outright, a crash in compiled code) breaks a
    :class:`~concurrent.futures.ProcessPoolExecutor`: every job it held fails at
    once. The engine then finds which job was running in the process that died (each
    worker notes every job it starts, with its pid, and the dead process is the one
    whose exit was not the pool's own ending of the others), gives that job a failed
    row saying how its worker stopped, starts a new pool and runs the others again.
    Where the dead process cannot be told apart (it stopped with the signal the pool
    ends the others with, or its job was not noted), every job the pool held counts a
    death and is run
    again alone; one that has been in a dying worker :data:`DEATHS_ALLOWED` times is
    a failed row.

    Parameters
    ----------
    workers
        How many processes; default: the cores this process may use.
    target
        What a worker runs for a job (default :func:`~.jobs.run_job`); a module-level
        function, for the workers to find it.
    """

    def __init__(
        self, workers: int | None = None, target: Callable[[Job], dict[str, Any]] = run_job
    ) -> None:
        self.workers = _check_workers(workers)
        self._context = _worker_context()
        self.start_method = self._context.get_start_method()
        self._target = target
        self._starts_queue: Any = None
        self._pool = self._new_pool()
        self._jobs: dict[Future, Job] = {}  # every future not yet finished: its job
        self._ids: set[str] = set()  # their jobs' ids
        self._queue: deque[Future] = deque()  # waiting for a worker
        self._inner: dict[Future, Future] = {}  # the pool's future → the engine's
        self._running_in: dict[str, int] = {}  # job id → the pid of the worker running it
        self._deaths: dict[str, int] = {}  # job id → dying workers it was running in
        self._started: dict[str, float] = {}  # job id → when it was submitted

    def _new_pool(self) -> ProcessPoolExecutor:
        # A queue of its own per pool: a worker killed while writing to it may leave
        # it locked.
        self._starts_queue = self._context.SimpleQueue()
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self._context,
            initializer=_note_starts,
            initargs=(self._starts_queue,),
        )

    def submit(self, job: Job) -> Future:
        """Queue ``job`` for a worker."""
        outer: Future = Future()
        self._jobs[outer] = job
        self._ids.add(job.id)
        self._queue.append(outer)
        self._fill()
        return outer

    def _fill(self) -> None:
        """Give the pool queued jobs while a worker is free; a job that was running in
        a dying worker (a suspect) runs alone."""

        def suspect(outer: Future) -> bool:
            return self._deaths.get(self._jobs[outer].id, 0) > 0

        while self._queue and len(self._inner) < self.workers:
            if any(suspect(o) for o in self._inner.values()):
                return
            ahead = next((o for o in self._queue if suspect(o)), None)
            if ahead is not None and self._inner:
                return  # wait for the pool to empty, then run the suspect alone
            outer = ahead if ahead is not None else self._queue[0]
            job = self._jobs[outer]
            try:
                inner = self._pool.submit(_run_noted, self._target, job)
            except BrokenProcessPool:
                # A worker died since the last wait: the jobs the pool holds finish
                # with that error, and the next wait recovers them and this one. A
                # pool that holds none is replaced here.
                if self._inner:
                    return
                self._pool.shutdown(wait=True)
                self._pool = self._new_pool()
                continue
            self._queue.remove(outer)
            self._started[job.id] = time.perf_counter()
            self._inner[inner] = outer

    def finished(self, futures: Iterable[Future]) -> Iterator[Future]:
        """The futures as they finish; a rollout whose worker died finishes with a
        failed row (see the class)."""
        waiting = set(futures)
        for outer in list(waiting):
            if outer.done():
                waiting.discard(outer)
                yield outer
        while waiting:
            self._fill()
            inner = list(self._inner)
            if not inner:
                return  # cancelled, or not this engine's
            done, _ = wait(inner, return_when=FIRST_COMPLETED)
            self._read_starts()
            broken = False
            settled = []
            for future in done:
                if not future.cancelled() and isinstance(future.exception(), BrokenProcessPool):
                    broken = True
                    continue
                outer = self._inner.pop(future)
                self._settle(outer, future)
                settled.append(outer)
            if broken:
                settled += self._recover()
            self._fill()
            for outer in settled:
                if outer in waiting:
                    waiting.discard(outer)
                    yield outer

    def _settle(self, outer: Future, inner: Future) -> None:
        """Give ``outer`` what the pool's ``inner`` future holds."""
        job = self._jobs.pop(outer, None)
        if job is not None:
            self._ids.discard(job.id)
            self._running_in.pop(job.id, None)
            self._started.pop(job.id, None)
        if inner.cancelled():
            outer.cancel()
            outer.set_running_or_notify_cancel()
        elif inner.exception() is not None:
            outer.set_exception(inner.exception())
        else:
            outer.set_result(inner.result())

    def _recover(self) -> list[Future]:
        """After a worker died: the failed rows of the jobs that were running in it,
        the rows of those that finished before, and the others queued again for a new
        pool. Returns the futures finished."""
        # The pool's processes by pid (a private attribute: without it there is no
        # telling which process died, and every job that was running counts a death).
        processes = dict(getattr(self._pool, "_processes", None) or {})
        self._pool.shutdown(wait=True)  # the others are ended and joined: exit codes
        self._read_starts()
        finished, lost = [], []
        for inner, outer in self._inner.items():
            if inner.done() and not isinstance(inner.exception(), BrokenProcessPool):
                self._settle(outer, inner)  # finished before the pool broke
                finished.append(outer)
            else:
                lost.append(outer)
        self._inner.clear()
        # The dead: the workers that did not stop by the pool's own terminate().
        dead = {
            pid: p.exitcode
            for pid, p in processes.items()
            if p.exitcode is not None and p.exitcode != -signal.SIGTERM
        }
        running = {o: self._running_in.get(self._jobs[o].id) for o in lost if o in self._jobs}
        culprits = [outer for outer, pid in running.items() if pid in dead]
        if not culprits:  # no telling which: every job the pool held counts a death
            for outer in running:
                job_id = self._jobs[outer].id
                self._deaths[job_id] = self._deaths.get(job_id, 0) + 1
                if self._deaths[job_id] >= DEATHS_ALLOWED:
                    culprits.append(outer)
        for outer in culprits:
            job = self._jobs.pop(outer)
            self._ids.discard(job.id)
            pid = running[outer]
            how = _death(dead.get(pid, -signal.SIGTERM) if pid is not None else None)
            error = f"WorkerDied: the worker process running this rollout (pid {pid}) {how}"
            if self._deaths.get(job.id, 0) >= DEATHS_ALLOWED:
                error += f", {self._deaths[job.id]} times"
            wall = time.perf_counter() - self._started.pop(job.id, time.perf_counter())
            self._running_in.pop(job.id, None)
            outer.set_result(failed_row(job, error, wall))
            finished.append(outer)
        self._pool = self._new_pool()
        for outer in reversed(lost):  # back at the head of the queue, in their order
            if outer in self._jobs:
                self._running_in.pop(self._jobs[outer].id, None)
                self._queue.appendleft(outer)
        return finished

    def _read_starts(self) -> None:
        """Note which worker each job started in, from what the workers said."""
        queue = self._starts_queue
        while not queue.empty():
            job_id, pid = queue.get()
            if job_id in self._ids:
                self._running_in[job_id] = pid

    def result(self, future: Future) -> dict[str, Any]:
        """The row of a finished future."""
        return future.result()

    def cancel(self, futures: Iterable[Future]) -> None:
        """Cancel the futures not yet started."""
        chosen = set(futures)
        for outer in [o for o in self._queue if o in chosen]:
            self._queue.remove(outer)
        for inner, outer in list(self._inner.items()):
            if outer in chosen and inner.cancel():
                del self._inner[inner]
        for outer in chosen:
            if outer in self._jobs and outer not in self._inner.values():
                self._ids.discard(self._jobs.pop(outer).id)
                outer.cancel()

    def close(self) -> None:
        """Stop the workers; a rollout still running is abandoned."""
        self._queue.clear()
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
        self._jobs: dict[str, Job] = {}  # a future's key → its job

    def submit(self, job: Job) -> Any:
        """Start ``job`` on a worker (its key is the job's id: resubmitting a running
        job does not run it twice)."""
        future = self._client.submit(run_job, job, key=f"rollout-{job.id}", pure=False)
        self._jobs[future.key] = job
        return future

    def finished(self, futures: Iterable[Any]) -> Iterator[Any]:
        """The futures as they finish."""
        return iter(self._distributed.as_completed(list(futures)))

    def result(self, future: Any) -> dict[str, Any]:
        """The row of a finished future: a failed row, saying so, for a rollout whose
        workers died every time the scheduler gave it to one (Dask's ``KilledWorker``,
        after its ``allowed-failures``)."""
        try:
            return future.result()
        except self._distributed.KilledWorker as error:
            job = self._jobs[future.key]
            return failed_row(job, f"WorkerDied: every worker running this rollout died: {error}")
        finally:
            self._jobs.pop(future.key, None)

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
