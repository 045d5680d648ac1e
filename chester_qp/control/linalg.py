"""Small linear-algebra figures of a step's records."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..jit import kernel

__all__ = ["condition_numbers", "row_condition_numbers", "stacked_condition_numbers"]

_RANK_FLOOR = 1e-16  # σ²_min at or below this fraction of σ²_max: no rank (σ ratio 1e8)
# Rows whose cosine is below this are orthogonal to working precision.
_ORTHOGONAL = 1e-15
_MAX_SWEEPS = 30  # one-sided Jacobi converges quadratically: a few sweeps suffice


def condition_numbers(blocks: Sequence[np.ndarray]) -> np.ndarray:
    r"""``σ_max / σ_min`` of every matrix; ``inf`` where it has fewer columns than rows,
    no entries, or :math:`\sigma_{min}^2 \le 10^{-16} \sigma_{max}^2`.

    Blocks of one shape are handled together (:func:`stacked_condition_numbers`).
    """
    cond = np.full(len(blocks), np.inf)
    shapes: dict[tuple[int, int], list[int]] = {}
    for k, J in enumerate(blocks):
        shapes.setdefault(J.shape, []).append(k)
    for members in shapes.values():
        cond[members] = stacked_condition_numbers(np.stack([blocks[k] for k in members]))
    return cond


def stacked_condition_numbers(J: np.ndarray) -> np.ndarray:
    r""":func:`condition_numbers` of a stack of matrices of one shape ``(count, m, c)``,
    by :func:`row_condition_numbers`."""
    count, m, c = J.shape
    cond = np.full(count, np.inf)
    if c < m or m == 0 or c == 0 or count == 0:
        return cond
    row_condition_numbers(np.ascontiguousarray(J, dtype=float), _RANK_FLOOR, cond)
    return cond


@kernel
def row_condition_numbers(J, floor, out):
    r""":math:`\sigma_{max} / \sigma_{min}` of every matrix of ``J`` ``(count, m, c)``,
    :math:`m \le c`, into ``out``; ``inf`` where :math:`\sigma_{min}^2 \le`
    ``floor`` :math:`\sigma_{max}^2`.

    One-sided Jacobi (Hestenes) on the rows: plane rotations of pairs of rows
    :math:`(a_i, a_j)` by the angle that makes them orthogonal,

    .. math::

        \zeta = \frac{\|a_j\|^2 - \|a_i\|^2}{2\, a_i \cdot a_j},\quad
        t = \frac{\operatorname{sign}\zeta}{|\zeta| + \sqrt{1 + \zeta^2}},\quad
        \begin{pmatrix} a_i \\ a_j \end{pmatrix} \leftarrow
        \frac{1}{\sqrt{1 + t^2}}
        \begin{pmatrix} 1 & -t \\ t & 1 \end{pmatrix}
        \begin{pmatrix} a_i \\ a_j \end{pmatrix},

    swept over every pair until every pair's cosine is below 1e-15. The rows are
    then :math:`U^T J` for an orthogonal :math:`U`, and their norms the singular
    values. Each rotation is orthogonal, so :math:`\sigma_{min}` keeps a relative
    accuracy of about :math:`\epsilon\,\kappa` (the eigenvalues of :math:`J J^T`
    only :math:`\epsilon\,\kappa^2`), and a few-row matrix costs a few dozen
    products, where LAPACK's call costs microseconds."""
    count, m, c = J.shape
    R = np.empty((m, c))
    for k in range(count):
        R[:, :] = J[k]
        for _ in range(_MAX_SWEEPS):
            rotated = False
            for i in range(m - 1):
                for j in range(i + 1, m):
                    a = b = g = 0.0
                    for col in range(c):
                        a += R[i, col] * R[i, col]
                        b += R[j, col] * R[j, col]
                        g += R[i, col] * R[j, col]
                    if abs(g) <= _ORTHOGONAL * math.sqrt(a * b):
                        continue
                    rotated = True
                    zeta = (b - a) / (2.0 * g)
                    t = 1.0 / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                    if zeta < 0.0:
                        t = -t
                    cs = 1.0 / math.sqrt(1.0 + t * t)
                    sn = cs * t
                    for col in range(c):
                        ri, rj = R[i, col], R[j, col]
                        R[i, col] = cs * ri - sn * rj
                        R[j, col] = sn * ri + cs * rj
            if not rotated:
                break
        low = high = 0.0
        for i in range(m):
            s2 = 0.0
            for col in range(c):
                s2 += R[i, col] * R[i, col]
            if i == 0 or s2 < low:
                low = s2
            if s2 > high:
                high = s2
        out[k] = math.sqrt(high / low) if low > floor * high else np.inf
