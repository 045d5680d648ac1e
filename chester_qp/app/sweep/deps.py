"""The sweep extra's dependencies, imported when first needed."""

from __future__ import annotations

import importlib
from types import ModuleType

from ...errors import MissingDependencyError

__all__ = ["require"]

# What each import is installed by.
_PACKAGES = {
    "pandas": "pandas",
    "pyarrow": "pyarrow",
    "optuna": "optuna",
    "distributed": "dask[distributed]",
    "dask": "dask[distributed]",
}


def require(module: str) -> ModuleType:
    """Import ``module`` (``"pandas"``, ``"distributed"``, ``"optuna"``…), or raise a
    :class:`~chester_qp.errors.MissingDependencyError` saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        top = module.split(".")[0]
        raise MissingDependencyError(
            f"sweeps and tuning need {_PACKAGES.get(top, top)}, which is not installed "
            f'({error}): pip install "chester_qp[sweep]"'
        ) from None
