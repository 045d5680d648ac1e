"""Small linear-algebra figures of a step's records."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["condition_numbers", "stacked_condition_numbers"]

_RANK_FLOOR = 1e-16  # σ²_min at or below this fraction of σ²_max: no rank (σ ratio 1e8)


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
    r""":func:`condition_numbers` of a stack of matrices of one shape ``(count, m, c)``:
    :math:`\sigma^2` are the eigenvalues of :math:`J J^T` (m × m, m ≤ c), cheaper than
    an SVD on small matrices."""
    count, m, c = J.shape
    cond = np.full(count, np.inf)
    if c < m or m == 0 or c == 0 or count == 0:
        return cond
    sigma2 = np.linalg.eigvalsh(J @ J.transpose(0, 2, 1))
    ok = sigma2[:, 0] > _RANK_FLOOR * sigma2[:, -1]
    cond[ok] = np.sqrt(sigma2[ok, -1] / sigma2[ok, 0])
    return cond
