"""What a sweep's forkserver loads once, for every worker forked from it.

A sweep on local processes forks its workers from one server process
(:mod:`multiprocessing`'s ``forkserver``, see
:class:`~chester_qp.app.sweep.engines.ProcessEngine`). Importing this module there
imports chester_qp and runs every mode's controller for a few steps of the skate, so
that the compiled kernels are loaded (from numba's disk cache, or compiled into it)
once, in the server: a worker forked from it starts with them, instead of each worker
importing chester_qp and loading every kernel itself before its first rollout. The
skate's robot is kept too (:func:`~chester_qp.app.sweep.jobs.remember_robot`): a
worker's first rollout of the skate (of any overrides outside the tables its robot is
made of) does not build one.
"""

from __future__ import annotations

__all__ = ["warm"]


def warm() -> None:
    """Run two steps of the skate in every mode (the kernels they call are loaded).

    Nothing it raises leaves it: a server that could not warm up still forks workers,
    which then load the kernels themselves.
    """
    try:
        from ..files import file_sha256
        from ..scenario import load_scenario
        from ..scenario.loader import resolve_scenario
        from .jobs import remember_robot

        path = resolve_scenario("skate")
        skate = load_scenario(path)
        for mode in ("hqp", "weighted", "dls"):
            skate.run(duration=2 * skate.dt, mode=mode, clearance=False)
        # The skate's robot, for the workers' first rollouts of it (they build none).
        remember_robot(file_sha256(path), {}, skate.robot)
    except Exception:  # the workers' own first rollouts load what they need
        pass


warm()
