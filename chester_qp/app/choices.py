"""The run choices the command line and the viewer share: controller modes and QP
solvers, refused before anything starts when unknown."""

from __future__ import annotations

from collections.abc import Sequence

from ..errors import check_name

__all__ = ["check_run_choices"]


def check_run_choices(modes: Sequence[str], solver: str | None = None) -> None:
    """Refuse an unknown mode or QP solver before any run (or server) starts.

    Parameters
    ----------
    modes
        Controller modes (``"hqp"``, ``"weighted"``, ``"dls"``).
    solver
        A QP backend's name, or None for the scenario's.

    Raises
    ------
    UnknownNameError
        A mode or a solver not among the valid choices (named in the message; the
        solvers are those installed).
    """
    from ..control.controller import MODES
    from ..solvers import installed_solvers

    for mode in modes:
        check_name("mode", mode, MODES, show_all=True)
    if solver is not None:
        check_name("QP solver", solver, installed_solvers(), show_all=True)
