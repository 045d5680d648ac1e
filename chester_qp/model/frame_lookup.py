"""A robot's frames by name: its bodies and sites, the body each is fixed in and
its offset there, and the joints that move one frame relative to another.

:class:`FrameLookup` is the part of :class:`~chester_qp.model.robot.Robot` that
answers these by name (an unknown name raises an
:class:`~chester_qp.errors.UnknownNameError` with the valid choices).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..errors import check_name
from .frames import moving_dofs
from .joints import element_names

__all__ = ["FrameLookup"]


class FrameLookup:
    """Frame names and lookups of a MuJoCo model (see :class:`Robot`'s
    ``frame_names`` and ``body_names``)."""

    body_names: list[str]
    frame_names: list[str]
    mj_model: mujoco.MjModel

    def _frame_tables(self, m: mujoco.MjModel) -> None:
        """The frame names of ``m`` and every frame's body and fixed offset."""
        self.body_names: list[str] = element_names("body", [m.body(i).name for i in range(m.nbody)])
        site_names = element_names(
            "site", [m.site(i).name for i in range(m.nsite)], self.body_names
        )
        self.frame_names: list[str] = self.body_names[1:] + site_names
        # Every frame as its body and, for a site, its fixed offset in that body.
        self._frames: dict[str, tuple[int, tuple[np.ndarray, np.ndarray] | None]] = {
            name: (b, None) for b, name in enumerate(self.body_names)
        }
        for s, name in enumerate(site_names):
            rotation = np.empty(9)
            mujoco.mju_quat2Mat(rotation, m.site_quat[s])
            offset = (m.site_pos[s].copy(), rotation.reshape(3, 3))
            self._frames[name] = (int(m.site_bodyid[s]), offset)

    def _frame(self, frame: str) -> tuple[int, tuple[np.ndarray, np.ndarray] | None]:
        check_name("frame", frame, self._frames)
        return self._frames[frame]

    def body_id(self, frame: str) -> int:
        """MuJoCo body id of a frame (a site's body for a site);
        :class:`UnknownNameError` for an unknown name."""
        return self._frame(frame)[0]

    def frame_body(self, frame: str) -> tuple[int, np.ndarray, np.ndarray]:
        """The body a frame is fixed in and its offset there.

        Returns
        -------
        body, position, rotation
            The MuJoCo body id, and the frame's position ``(3,)`` and rotation
            ``(3, 3)`` in the body's frame: zero and the identity for a body, the
            site's ``pos`` and ``quat`` for a site. The frame's world pose is
            ``x_b + R_b position`` and ``R_b rotation``.
        """
        body, offset = self._frame(frame)
        if offset is None:
            return body, np.zeros(3), np.eye(3)
        return body, offset[0].copy(), offset[1].copy()

    def moving_joints(self, frame: str, relative_to: str | None = None) -> list[int]:
        """Dof indices (tangent space) of the joints that can move ``frame`` relative
        to ``relative_to``: those on the chain of one of the two, not on both (see
        :func:`~chester_qp.model.frames.moving_dofs`)."""
        body = self.body_id(frame)
        ref = self.body_id(relative_to) if relative_to is not None else 0
        return moving_dofs(self.mj_model, body, ref)

    def _check_frames(self, frame: str, relative_to: str | None) -> None:
        self._frame(frame)
        if relative_to is not None:
            self._frame(relative_to)
