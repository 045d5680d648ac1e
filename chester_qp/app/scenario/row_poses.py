"""The world poses a run's record reads at the configuration each step ended on.

A point task's error at a step's end is read from the world poses of its frame's and
its reference's bodies there, and the clearance measured after the run from the
collision shapes' poses at every ``every``-th step's end. Both are what
``mj_kinematics`` computes at that configuration, and a controller's next step
computes them at the start of its own kinematics when it starts where the previous
one ended (``hqp``, ``weighted``): :class:`RowPoses` takes them from the controller's
data then, and poses the other rows with ``mj_kinematics`` of its own, a batch at a
time (the same model, the same ``qpos``: the same numbers). Those are posed in one
compiled call where MuJoCo's C function can be had
(:func:`~chester_qp.model.native.kinematics_function`): the same function on the
same data, without a row's Python.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ...jit import kernel
from ...model.native import address, kinematics_function
from ...model.spares import ThreadSpare

__all__ = ["RowPoses", "pose_rows"]

# Each thread's data of its last run, for its next run of the same model: a new
# MjData clears its whole arena (about 1.5 ms for Chester's, 0.75 µs per step of a
# 20 s run), and nothing of a previous run's state is read (qpos is written before
# every kinematics).
_SPARE: ThreadSpare[mujoco.MjData] = ThreadSpare()


class RowPoses:
    """Body poses of a batch of a run's rows, and the collision shapes' poses of the
    rows a clearance measures.

    Parameters
    ----------
    model
        The robot's MuJoCo model.
    size
        Rows per batch.
    bodies
        Whether body poses are kept (a run with point tasks to measure).
    rows
        Rows of the run.
    every
        The clearance measures rows ``0, every, 2·every, …``: their shapes' poses are
        kept too; None for no clearance.

    Attributes
    ----------
    xpos, xmat
        ``(size, nbody, 3)`` and ``(size, nbody, 9)``: every body's world pose per
        batch row (one copy of MuJoCo's arrays is cheaper than picking the bodies);
        no bodies without ``bodies``.
    own
        ``(size,)``: the batch rows whose poses :meth:`pose_own` is still to compute.
    data
        The MuJoCo data of the poses computed here: this thread's previous run's, if
        it ran the same model and gave it back (:meth:`release`), else a new one.
    """

    def __init__(
        self, model: mujoco.MjModel, size: int, bodies: bool, rows: int, every: int | None
    ) -> None:
        spare = _SPARE.take(model)  # this run's alone until it gives it back (release)
        self.data = mujoco.MjData(model) if spare is None else spare
        self.model = model
        self.bodies = bodies
        count = model.nbody if bodies else 0
        self.xpos = np.zeros((size, count, 3))
        self.xmat = np.zeros((size, count, 9))
        self.own = np.zeros(size, dtype=bool)
        self.every = 0 if every is None else max(1, int(every))
        measured = len(range(0, rows, self.every)) if self.every else 0
        self.centres = np.empty((measured, model.ngeom, 3))
        self.axes = np.empty((measured, model.ngeom, 9))
        self.posed = np.zeros(measured, dtype=bool)
        # Views of the MuJoCo arrays read at every step, taken once per data (each
        # attribute read of an MjData makes a new array object).
        self.views: dict[int, tuple[np.ndarray, ...]] = {}
        self.view(self.data)

    def view(self, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
        """``(qpos, xpos, xmat, geom_xpos, geom_xmat)`` of ``data``, views kept."""
        views = self.views.get(id(data))
        if views is None:
            views = (data.qpos, data.xpos, data.xmat, data.geom_xpos, data.geom_xmat)
            self.views[id(data)] = views
        return views

    def take(self, k: int, i: int, data: mujoco.MjData, q_row: np.ndarray) -> None:
        """Row ``i`` of the run (row ``k`` of the batch) ended on ``q_row``: keep its
        poses from ``data`` when that holds the kinematics of ``q_row`` (the same
        bytes: a -0.0 for a 0.0 only costs a kinematics of our own), else leave them
        to :meth:`pose_own`."""
        qpos, xpos, xmat, geom_xpos, geom_xmat = self.view(data)
        if data is self.data or qpos.tobytes() != q_row.tobytes():
            self.own[k] = self.bodies or (self.every > 0 and i % self.every == 0)
            return
        self.own[k] = False
        if self.bodies:
            self.xpos[k] = xpos
            self.xmat[k] = xmat
        if self.every and i % self.every == 0:
            self._keep_shapes(i // self.every, geom_xpos, geom_xmat)

    def pose_own(self, start: int, count: int, q: np.ndarray) -> None:
        """Pose the rows of the batch that starts at the run's row ``start`` and has
        ``count`` rows, where :attr:`own` says, from the run's configurations ``q``
        (nothing else of the model's state is read)."""
        qpos, xpos, xmat, geom_xpos, geom_xmat = self.view(self.data)
        native = kinematics_function()
        if native is not None:
            pose_rows(
                native, address(self.model), address(self.data), qpos, xpos, xmat,
                geom_xpos, geom_xmat, q, start, self.own[:count], self.bodies, self.xpos,
                self.xmat, self.every, self.centres, self.axes, self.posed,
            )  # fmt: skip
            return
        model, data, kinematics, every = self.model, self.data, mujoco.mj_kinematics, self.every
        for k in np.flatnonzero(self.own[:count]).tolist():
            i = start + k
            qpos[:] = q[i]
            kinematics(model, data)
            if self.bodies:
                self.xpos[k] = xpos
                self.xmat[k] = xmat
            if every and i % every == 0:
                self._keep_shapes(i // every, geom_xpos, geom_xmat)

    def _keep_shapes(self, j: int, geom_xpos: np.ndarray, geom_xmat: np.ndarray) -> None:
        """Keep the shapes' poses of the clearance's ``j``-th row."""
        self.centres[j] = geom_xpos
        self.axes[j] = geom_xmat
        self.posed[j] = True

    def release(self) -> None:
        """Leave :attr:`data` to this thread's next run of the model (once the poses,
        and the clearance measured on the data, are done with)."""
        _SPARE.leave(self.model, self.data)

    def shapes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(centres, axes, posed)``: the shapes' poses of the clearance's rows, and
        which of them were kept (the others are for the clearance to pose)."""
        return self.centres, self.axes, self.posed


@kernel
def pose_rows(
    kinematics, model, data, qpos, xpos, xmat, geom_xpos, geom_xmat, q, start, own, bodies,
    X, XM, every, centres, axes, posed,
):  # fmt: skip
    """:meth:`RowPoses.pose_own` in one compiled call: for every batch row ``k`` that
    ``own`` names, ``qpos[:] = q[start + k]``, then ``kinematics(model, data)``
    (:func:`~chester_qp.model.native.kinematics_function`, on the addresses of the
    model and of the data whose views ``qpos`` … ``geom_xmat`` are), and the poses
    kept: the bodies' into ``X[k]`` and ``XM[k]`` (with ``bodies``), the shapes' of
    every ``every``-th run row into ``centres``, ``axes`` and ``posed``."""
    for k in range(own.size):
        if not own[k]:
            continue
        i = start + k
        qpos[:] = q[i]
        kinematics(model, data)
        if bodies:
            X[k] = xpos
            XM[k] = xmat
        if every > 0 and i % every == 0:
            j = i // every
            centres[j] = geom_xpos
            axes[j] = geom_xmat
            posed[j] = True
