"""Poses and Jacobians of a robot's named frames at a configuration, by MuJoCo (and
positions by pinocchio, the second opinion).

Each :class:`~chester_qp.model.robot.Robot` has one :class:`FrameKinematics` with its
own ``MjData``; its calls are serialised by a lock, so a robot may be asked for frames
from several threads at once (each call then waits for the one before).
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import InvalidInputError
from .frames import relative_jacobian, relative_position
from .pinocchio_view import PinocchioView

__all__ = ["FrameKinematics", "Frames"]

# Every frame by name: its MuJoCo body and, for a site, its fixed offset (position,
# rotation) in that body.
Frames = dict[str, tuple[int, tuple[np.ndarray, np.ndarray] | None]]


class FrameKinematics:
    """Frame poses and Jacobians from a checked configuration and known frame names.

    Parameters
    ----------
    model
        The MuJoCo model.
    frames
        Every frame's body and offset.
    body_names
        MuJoCo's bodies by id (for messages).
    """

    def __init__(self, model: mujoco.MjModel, frames: Frames, body_names: list[str]) -> None:
        self.model, self.frames, self.body_names = model, frames, body_names
        self.data = mujoco.MjData(model)
        self._lock = threading.Lock()

    def _forward(self, q: np.ndarray) -> mujoco.MjData:
        data = self.data
        data.qpos[:] = q
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_comPos(self.model, data)
        return data

    def _world_pose(self, data: mujoco.MjData, frame: str) -> tuple[np.ndarray, np.ndarray]:
        body, offset = self.frames[frame]
        p, R = data.xpos[body].copy(), data.xmat[body].reshape(3, 3).copy()
        if offset is None:
            return p, R
        return p + R @ offset[0], R @ offset[1]

    def pose(
        self, q: np.ndarray, frame: str, relative_to: str | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position and rotation of ``frame`` in ``relative_to`` (``None``: the world)."""
        with self._lock:
            data = self._forward(q)
            p, R = self._world_pose(data, frame)
            if relative_to is None:
                return p, R
            p_ref, R_ref = self._world_pose(data, relative_to)
        return relative_position(p, p_ref, R_ref), R_ref.T @ R

    def _jacobian(
        self, data: mujoco.MjData, frame: str, rotation: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        m = self.model
        body, offset = self.frames[frame]
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv)) if rotation else None
        if offset is None:
            mujoco.mj_jacBody(m, data, jacp, jacr, body)
        else:
            mujoco.mj_jac(m, data, jacp, jacr, self._world_pose(data, frame)[0], body)
        return jacp, jacr

    def jacobian(self, q: np.ndarray, frame: str, relative_to: str | None) -> np.ndarray:
        """``(3, nv)`` Jacobian of the frame's origin seen from ``relative_to``."""
        with self._lock:
            data = self._forward(q)
            jacp, _ = self._jacobian(data, frame, rotation=False)
            if relative_to is None or (
                self.frames[relative_to][0] == 0 and self.frames[relative_to][1] is None
            ):
                return jacp
            jacp_ref, jacr_ref = self._jacobian(data, relative_to, rotation=True)
            assert jacr_ref is not None
            p, _ = self._world_pose(data, frame)
            p_ref, R_ref = self._world_pose(data, relative_to)
        return relative_jacobian(p, jacp, p_ref, R_ref, jacp_ref, jacr_ref)

    def pinocchio_position(
        self, view: PinocchioView, q: np.ndarray, frame: str, relative_to: str | None
    ) -> np.ndarray:
        """The frame's position in ``relative_to``, by pinocchio."""
        with self._lock:
            oMf = view.placements(q)
            p, _ = self._pin_pose(view, oMf, frame)
            if relative_to is None:
                return p
            p_ref, R_ref = self._pin_pose(view, oMf, relative_to)
        return relative_position(p, p_ref, R_ref)

    def _pin_pose(
        self, view: PinocchioView, oMf: list[pin.SE3], frame: str
    ) -> tuple[np.ndarray, np.ndarray]:
        body, offset = self.frames[frame]
        if body not in view.body_frames:
            raise InvalidInputError(
                f"pinocchio's model has no body named {self.body_names[body]!r} (the body "
                f"of frame {frame!r}); valid choices here: backend='mujoco'"
            )
        placement = oMf[view.body_frames[body]]
        if offset is None:
            return placement.translation.copy(), placement.rotation.copy()
        R = placement.rotation
        return placement.translation + R @ offset[0], R @ offset[1]
