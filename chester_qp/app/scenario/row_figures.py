"""The task figures of many steps at once, from the rows each step kept.

A step's :attr:`~chester_qp.StepInfo.rows` (its rows ``J``, change ``x`` and wanted
change ``r``, and the layout of its tasks) hold what its task residuals, reach and
condition numbers are made of. :class:`RowFigures` copies them as the steps end and
turns a batch of them into figures at once
(:class:`~chester_qp.control.records.FigureLayout`): the same products as each step's
own, so the same numbers as :attr:`~chester_qp.StepInfo.task_residuals` and
:attr:`~chester_qp.StepInfo.condition` give step by step.

A step whose rows lie in one array of its own (the ``dls`` mode's,
:class:`~chester_qp.control.dls_stepper.PackedRows`) is kept as that array, with no
copy: the batch's rows are unpacked from the arrays stacked, when its figures are
computed (one copy of each per batch instead of four per step).
"""

from __future__ import annotations

import numpy as np

from ...control.dls_stepper import PackedRows
from ...control.records import FigureLayout, StepRows

__all__ = ["RowFigures"]


class RowFigures:
    """Steps' rows kept, and their figures written into a record's arrays.

    Parameters
    ----------
    task_residual, out_of_reach
        By task name, the record's residual and out-of-reach arrays (a value per row).
    condition
        By point task name, the record's condition numbers (a value per row).
    size
        Steps kept before their figures are computed.
    """

    def __init__(
        self,
        task_residual: dict[str, np.ndarray],
        out_of_reach: dict[str, np.ndarray],
        condition: dict[str, np.ndarray],
        size: int,
    ) -> None:
        self.task_residual, self.out_of_reach, self.condition = (
            task_residual,
            out_of_reach,
            condition,
        )
        self.size = size
        self.layout: FigureLayout | None = None
        self.J = self.x = self.r = self.scale = np.zeros(0)
        self.rows: list[int] = []  # the record's rows of the steps kept, in order
        # Steps kept as their own arrays (packed), with where their rows lie, and
        # their residuals' scales.
        self.packing: PackedRows | None = None
        self.arrays: list[np.ndarray] = []
        self.scales: list[float] = []

    def keep(self, i: int, rows: StepRows) -> None:
        """Copy row ``i``'s step rows; a full batch's figures are then computed."""
        J = rows.J
        other = rows.layout is not self.layout or J.shape != self.J.shape[1:]
        if other or self.packing is not None:
            self.compute()  # the rows kept so far have the old layout
            self.packing = None
            size = self.size
            self.layout = rows.layout
            # Each matrix in the memory order of the step's own (a product's order
            # of sums follows it): row-major, or column-major for a transposed view.
            if J.ndim == 2 and not J.flags.c_contiguous and J.flags.f_contiguous:
                self.J = np.empty((size, J.shape[1], J.shape[0])).transpose(0, 2, 1)
            else:
                self.J = np.empty((size, *J.shape))
            self.x = np.empty((size, *rows.x.shape))
            self.r = np.empty((size, *rows.r.shape))
            self.scale = np.empty(size)
        k = len(self.rows)
        self.J[k] = J
        self.x[k] = rows.x
        self.r[k] = rows.r
        self.scale[k] = rows.scale
        self.rows.append(i)
        if k + 1 == self.size:
            self.compute()

    def keep_packed(self, i: int, array: np.ndarray, packing: PackedRows, scale: float) -> None:
        """Keep row ``i``'s step as its own ``array`` (not copied: nothing writes it
        once its step has returned), whose rows lie where ``packing`` says; a full
        batch's figures are then computed."""
        self.keep_packed_rows(range(i, i + 1), [array], packing, [scale])

    def keep_packed_rows(
        self, rows: range, arrays: list[np.ndarray], packing: PackedRows, scales: list[float]
    ) -> None:
        """Keep many rows' steps as :meth:`keep_packed` keeps one (``rows``, in order,
        and each one's array and scale); a full batch's figures are then computed."""
        if packing is not self.packing:
            self.compute()  # the rows kept so far are laid out otherwise
            self.packing, self.layout = packing, packing.layout
        self.arrays.extend(arrays)
        self.scales.extend(scales)
        self.rows.extend(rows)
        if len(self.rows) >= self.size:
            self.compute()

    def compute(self) -> None:
        """Write the residuals, reach and condition numbers of the rows kept."""
        count, layout = len(self.rows), self.layout
        if count == 0 or layout is None:
            return
        if self.packing is not None:
            # One concatenation of the steps' arrays (all of one size): the same
            # numbers as stacking them, for less.
            outs = np.concatenate(self.arrays).reshape(len(self.arrays), -1)
            J, x, r = self.packing.unpack(outs)
            scale = np.array(self.scales)
            self.arrays, self.scales = [], []
        else:
            J, x, r, scale = self.J[:count], self.x[:count], self.r[:count], self.scale[:count]
        self._write(np.array(self.rows), layout, J, x, r, scale)
        self.rows = []

    def _write(
        self,
        index: np.ndarray,
        layout: FigureLayout,
        J: np.ndarray,
        x: np.ndarray,
        r: np.ndarray,
        scale: np.ndarray,
    ) -> None:
        """The figures of the steps whose rows are stacked in ``J``, ``x``, ``r`` and
        ``scale``, written at the record's rows ``index``."""
        # The same products as the step's own A @ dq - r (one matmul per matrix).
        misfit = np.matmul(J, x[..., None])[..., 0] - r
        residuals = layout.residuals(misfit, scale)
        far = layout.out_of_reach(residuals)
        for j, name in enumerate(layout.names):
            if name in self.task_residual:
                self.task_residual[name][index] = residuals[:, j]
                self.out_of_reach[name][index] = far[:, j]
        condition = layout.condition(J)
        for values in self.condition.values():
            values[index] = np.nan
        for j, name in enumerate(layout.condition_names):
            if name in self.condition:
                self.condition[name][index] = condition[:, j]
