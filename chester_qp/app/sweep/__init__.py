"""Sweeps and tuning: many rollouts of a scenario, on local processes or a Dask cluster.

The parts, one job each:

- :mod:`.space`: the points of a sweep (a grid of values, draws of distributions);
- :mod:`.jobs`: one rollout, its identity, and the row it gives;
- :mod:`.store`: the rows on disk, each whole, and their Parquet table;
- :mod:`.engines`: local processes or Dask, behind one interface;
- :mod:`.sweep`: :func:`sweep`, which runs the points that have no row yet;
- :mod:`.objective`: an expression of a row's figures, for tuning and ranking;
- :mod:`.tune`: :func:`tune`, an Optuna study run by the same engines;
- :mod:`.figures`: heat maps, Pareto fronts and the best settings of a sweep's table.

pandas, pyarrow, dask and optuna (``pip install "chester_qp[sweep]"``) are imported
when first needed.
"""

from .space import Choice, LogUniform, Space, Uniform
from .sweep import sweep
from .tune import TuneResult, tune

__all__ = ["Choice", "LogUniform", "Space", "TuneResult", "Uniform", "sweep", "tune"]
