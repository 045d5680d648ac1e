"""Where the shipped robot models and scenarios live.

An installed wheel carries ``models/`` and ``tasks/`` inside the package, as
``chester_qp/data/models`` and ``chester_qp/data/scenarios``; a source
checkout (or an editable install) keeps them at the repository's root. Both are found.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from ..errors import ChesterError

_PACKAGE = Path(__file__).resolve().parent.parent


def _shipped(folder: str, installed: str) -> Path:
    # A wheel carries the repository's folder as chester_qp/data/<installed>.
    for candidate in (_PACKAGE / "data" / installed, _PACKAGE.parent / folder):
        if candidate.is_dir():
            return candidate
    raise ChesterError(
        f"the {folder}/ folder of chester_qp was not found next to {_PACKAGE}; "
        "reinstall the package"
    )


def models_dir() -> Path:
    """Folder of the shipped robot descriptions (``chester.urdf``)."""
    return _shipped("models", "models")


def tasks_dir() -> Path:
    """Folder of the shipped scenarios (``skate.toml``, ``crouch.toml``, ...)."""
    return _shipped("tasks", "scenarios")


def registry_robots() -> Path | None:
    """Folder of example-robot-data's robots (``pip install example-robot-data``), or
    ``None`` if that package is not installed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    folder = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return folder if folder.is_dir() else None
