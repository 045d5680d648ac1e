"""Small linear-algebra figures of a step's records."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["condition_numbers"]

_RANK_FLOOR = 1e-16  # σ²_min at or below this fraction of σ²_max: no rank (σ ratio 1e8)


def condition_numbers(blocks: Sequence[np.ndarray]) -> np.ndarray:
    r"""``σ_max / σ_min`` of every matrix; ``inf`` where it has fewer columns than rows,
    no entries, or :math:`\sigma_{min}^2 \le 10^{-16} \sigma_{max}^2`.

    Blocks of one shape are handled together: :math:`\sigma^2` are the eigenvalues of
    :math:`J J^T` (m × m, m ≤ columns), cheaper than an SVD on small matrices.
    """
    cond = np.full(len(blocks), np.inf)
    shapes: dict[tuple[int, int], list[int]] = {}
    for k, J in enumerate(blocks):
        shapes.setdefault(J.shape, []).append(k)
    for (m, c), members in shapes.items():
        if c < m or m == 0 or c == 0:
            continue
        J = np.stack([blocks[k] for k in members])
        sigma2 = np.linalg.eigvalsh(J @ J.transpose(0, 2, 1))
        ok = sigma2[:, 0] > _RANK_FLOOR * sigma2[:, -1]
        index = np.array(members)
        cond[index[ok]] = np.sqrt(sigma2[ok, -1] / sigma2[ok, 0])
    return cond
