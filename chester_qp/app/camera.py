"""The camera and floor of a scenario's pictures, as its ``[render]`` table sets them.

:class:`CameraSettings` is a camera that looks at a body of the robot from a fixed
direction; :data:`FLOORS` are the places the floor may be drawn. Both are plain
settings, read and checked when a scenario is loaded and used by :mod:`.render`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import InvalidInputError

__all__ = ["FLOORS", "FPS_RANGE", "CameraSettings", "check_fps"]

#: Where the floor is drawn: where the model has it, or just under the robot.
FLOORS = ("fixed", "follow")
#: The frame rates a video may have, in frames per second (inclusive).
FPS_RANGE = (1.0, 240.0)


def check_fps(fps: object, what: str = "fps") -> float:
    """``fps`` as a float within :data:`FPS_RANGE`, else :class:`~chester_qp.InvalidInputError`."""
    low, high = FPS_RANGE
    if isinstance(fps, (bool, str, bytes)) or not isinstance(fps, (int, float, np.number)):
        raise InvalidInputError(f"{what} must be a number of frames per second, got {fps!r}")
    if not low <= float(fps) <= high:
        raise InvalidInputError(
            f"{what} must be between {low:g} and {high:g} frames per second, got {fps!r}"
        )
    return float(fps)


@dataclass(frozen=True)
class CameraSettings:
    """A camera that looks at a body of the robot from a fixed direction.

    Attributes
    ----------
    body
        The frame looked at (its origin is the camera's target every frame).
    distance
        From the target to the camera (m).
    azimuth
        Horizontal direction the camera looks in, degrees counter-clockwise from the
        world's +x (MuJoCo's convention): 135 looks toward −x, +y, from in front of
        and to the right of a robot facing +x.
    elevation
        Degrees of the view direction above the horizontal; negative looks down.

    The defaults frame Chester's whole body and board, with the floor up to the
    horizon, from the side of its skating (right) legs.
    """

    body: str = "base_link"
    distance: float = 0.9
    azimuth: float = 135.0
    elevation: float = -28.0

    @classmethod
    def from_mapping(cls, settings: Mapping[str, Any] | CameraSettings | None) -> CameraSettings:
        """Settings from a scenario's ``camera`` table (missing keys take the defaults)."""
        if settings is None:
            return cls()
        if isinstance(settings, CameraSettings):
            return settings
        if not isinstance(settings, Mapping):
            raise InvalidInputError(
                f"camera must be a mapping {{body, distance, azimuth, elevation}}, got {settings!r}"
            )
        known = ("body", "distance", "azimuth", "elevation")
        unknown = [k for k in settings if k not in known]
        if unknown:
            raise InvalidInputError(
                f"unknown camera setting {unknown[0]!r}; valid keys: {', '.join(known)}"
            )
        values = {**asdict(cls()), **settings}
        for key in known[1:]:
            try:
                values[key] = float(values[key])
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"camera {key} must be a number, got {values[key]!r}"
                ) from None
            if not np.isfinite(values[key]):
                raise InvalidInputError(f"camera {key} must be finite, got {values[key]!r}")
        if values["distance"] <= 0:
            raise InvalidInputError(f"camera distance must be > 0 m, got {values['distance']}")
        return cls(str(values["body"]), values["distance"], values["azimuth"], values["elevation"])
