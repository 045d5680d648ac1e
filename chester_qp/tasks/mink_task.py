r"""Any :class:`mink.Task` in a level, with mink's own meaning.

mink defines a task by its error :math:`e`, Jacobian :math:`J`, cost :math:`W`, a gain
:math:`\alpha \in [0, 1]` (the fraction of the error corrected in one step, not a rate)
and a Levenberg–Marquardt damping :math:`\mu = \text{lm\_damping}\,\|W\alpha e\|^2`.
Its least-squares residual (mink's public ``compute_qp_residual``) is

.. math:: \min_{\Delta q} \|W J \Delta q + W \alpha e\|^2 + \mu \|\Delta q\|^2,

which chester_qp stacks as the rows :math:`(WJ,\ -W\alpha e)` and, for a task built
with ``lm_damping > 0``, :math:`n_v` more rows :math:`(\sqrt{\mu} I,\ 0)` in the same
level.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np

from ..errors import TaskDefinitionError
from ..model.frames import FrameRequests
from .base import TaskRows

__all__ = ["MinkTaskRows", "check_mink_task", "mink_task_rows"]


def check_mink_task(task: mink.Task, name: str) -> None:
    """Refuse a mink task whose gain lies outside mink's range [0, 1]."""
    gain = getattr(task, "gain", 1.0)
    if not 0.0 <= float(gain) <= 1.0:
        raise TaskDefinitionError(
            f"mink task {name!r}: gain {gain!r} is outside mink's range [0, 1] (mink's gain "
            "is the fraction of the error corrected per step; chester_qp's own tasks take "
            "a rate in 1/s instead)"
        )


def mink_task_rows(task: mink.Task, model: mujoco.MjModel) -> int:
    """Number of rows ``task`` takes in a stack: its error's, and ``nv`` more with
    Levenberg–Marquardt damping."""
    rows = int(np.size(task.cost))
    return rows + (model.nv if getattr(task, "lm_damping", 0.0) > 0.0 else 0)


class MinkTaskRows(TaskRows[mink.Task]):
    """mink tasks of a stack, each through mink's public residual."""

    needs_com = True
    needs_constraints = True  # mink's EqualityConstraintTask reads MuJoCo's efc rows

    def __init__(
        self,
        tasks: Sequence[mink.Task],
        starts: Sequence[int] | np.ndarray,
        model: mujoco.MjModel,
        frames: FrameRequests,
    ) -> None:
        super().__init__(tasks, starts, model, frames)
        self._sizes = [int(np.size(t.cost)) for t in tasks]
        self._damped = [mink_task_rows(t, model) > size for t, size in zip(tasks, self._sizes)]

    def evaluate(self, configuration, frames, dt, weighted, A, r, E) -> None:
        """The mink tasks' rows (see :class:`TaskRows` and the module docstring); the
        cost is mink's own, always applied."""
        for task, start, size, damped in zip(self.tasks, self.starts, self._sizes, self._damped):
            residual = task.compute_qp_residual(configuration)
            if residual is None:
                raise TaskDefinitionError(
                    f"{type(task).__name__} gives no least-squares residual: it cannot be "
                    "prioritised"
                )
            jac, wanted, mu = residual
            rows = slice(start, start + size)
            A[rows] = jac
            r[rows] = wanted
            # E (the error) is left at zero: mink's residual gives only α e, and a
            # second compute_error would double the cost of a mink task.
            if mu > 0.0 and not damped:
                raise TaskDefinitionError(
                    f"{type(task).__name__}: lm_damping was set after the controller was "
                    "built; build it again (its damping rows are laid out then)"
                )
            if damped:
                nv = A.shape[1]
                extra = slice(start + size, start + size + nv)
                A[extra] = np.sqrt(mu) * np.eye(nv)
                r[extra] = 0.0
