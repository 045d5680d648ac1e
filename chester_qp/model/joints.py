"""A robot's joints: names, types, where their coordinates sit in ``q`` and their
dofs in the tangent space, limits, and the checks of a configuration."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from ..errors import InvalidInputError, check_name
from .loading import unique_name

__all__ = ["QUATERNION_TOLERANCE", "JointTable", "element_names"]

_JOINT_TYPES = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}
#: How far from 1 the norm of a free or ball joint's quaternion in ``q`` may be.
QUATERNION_TOLERANCE = 1e-6


def element_names(kind: str, given: Sequence[str], taken: Sequence[str] = ()) -> list[str]:
    """Every element's name: its own, or ``{kind}{i}`` (``i`` its id) for an unnamed
    one, with ``_1``, ``_2``, ... appended where that name is taken."""
    used = {*given, *taken}
    names = []
    for i, name in enumerate(given):
        if not name or name in taken:
            name = unique_name(name or f"{kind}{i}", used)
            used.add(name)
        names.append(name)
    return names


class JointTable:
    """The joints of a MuJoCo model (see :class:`~chester_qp.model.robot.Robot` for
    the attributes, which the robot shares).

    Parameters
    ----------
    m
        The MuJoCo model.
    """

    def __init__(self, m: mujoco.MjModel) -> None:
        self.model = m
        self.nq: int = int(m.nq)
        self.nv: int = int(m.nv)
        given = [m.joint(i).name for i in range(m.njnt)]
        self.joint_names: list[str] = element_names("joint", given)
        self._joint = {name: i for i, name in enumerate(self.joint_names)}
        self._qpos_joint = np.repeat(np.arange(m.njnt), np.diff([*m.jnt_qposadr, m.nq]))
        one_dof = np.isin(m.jnt_type, [mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE])
        # A joint without limits has range (0, 0) in MuJoCo: it is unbounded.
        limited = m.jnt_limited.astype(bool) & one_dof
        lower = np.full(m.nq, -np.inf)
        upper = np.full(m.nq, np.inf)
        adr = m.jnt_qposadr[limited]
        lower[adr], upper[adr] = m.jnt_range[limited, 0], m.jnt_range[limited, 1]
        dof_joint = m.dof_jntid
        self.dof_qpos: np.ndarray = np.where(
            one_dof[dof_joint], m.jnt_qposadr[dof_joint], -1
        ).astype(int)
        self.dof_lower: np.ndarray = np.where(
            self.dof_qpos >= 0, lower[np.maximum(self.dof_qpos, 0)], -np.inf
        )
        self.dof_upper: np.ndarray = np.where(
            self.dof_qpos >= 0, upper[np.maximum(self.dof_qpos, 0)], np.inf
        )
        self.lower: np.ndarray = lower
        self.upper: np.ndarray = upper
        for array in (self.lower, self.upper, self.dof_lower, self.dof_upper, self.dof_qpos):
            array.setflags(write=False)
        # The first qpos index of every quaternion in q (free joints after their position).
        quats = [
            (j, int(m.jnt_qposadr[j]) + (3 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else 0))
            for j in range(m.njnt)
            if not one_dof[j]
        ]
        self._quat_joints = [j for j, _ in quats]
        self._quat_index = np.array([a for _, a in quats], dtype=int)[:, None] + np.arange(4)

    def _joint_id(self, name: str) -> int:
        check_name("joint", name, self._joint)
        return self._joint[name]

    def joint_type(self, name: str) -> str:
        """``"free"``, ``"ball"``, ``"slide"`` or ``"hinge"``."""
        return _JOINT_TYPES[int(self.model.jnt_type[self._joint_id(name)])]

    def joint_index(self, name: str) -> int:
        """Index in ``q`` of a hinge or slide joint.

        Raises
        ------
        UnknownNameError
            For an unknown name.
        InvalidInputError
            For a free or ball joint, which has several coordinates: use
            :meth:`joint_qpos` and :meth:`joint_dofs`.
        """
        j = self._joint_id(name)
        kind = self.joint_type(name)
        if kind in ("free", "ball"):
            raise InvalidInputError(
                f"joint {name!r} is a {kind} joint, with {self.joint_qpos(name).size} "
                f"coordinates in q and {self.joint_dofs(name).size} dofs; use "
                f"joint_qpos({name!r}) and joint_dofs({name!r}) for their indices"
            )
        return int(self.model.jnt_qposadr[j])

    def joint_qpos(self, name: str) -> np.ndarray:
        """Indices in ``q`` of a joint's coordinates (7 free, 4 ball, 1 otherwise)."""
        j = self._joint_id(name)
        start = int(self.model.jnt_qposadr[j])
        stop = int(self.model.jnt_qposadr[j + 1]) if j + 1 < self.model.njnt else self.nq
        return np.arange(start, stop)

    def joint_dofs(self, name: str) -> np.ndarray:
        """Indices in the tangent space (``dq``, Jacobian columns) of a joint's dofs
        (6 free: linear then angular, 3 ball, 1 otherwise)."""
        j = self._joint_id(name)
        start = int(self.model.jnt_dofadr[j])
        stop = int(self.model.jnt_dofadr[j + 1]) if j + 1 < self.model.njnt else self.nv
        return np.arange(start, stop)

    def check_configuration(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        """Return ``q`` as a float array, or raise :class:`InvalidInputError` if its
        shape is not ``(nq,)``, a value is not finite, or a free or ball joint's
        quaternion has a norm further than :data:`QUATERNION_TOLERANCE` from 1 (nothing
        is normalised silently)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise InvalidInputError(
                f"{name} must have shape ({self.nq},) (MuJoCo's qpos: one value per hinge "
                f"or slide, 7 per free and 4 per ball joint), got {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            joints = np.unique(self._qpos_joint[~np.isfinite(q)])
            bad = [self.joint_names[j] for j in joints]
            raise InvalidInputError(f"{name} has non-finite values at joints {bad}")
        if self._quat_joints:
            norms = np.linalg.norm(q[self._quat_index], axis=1)
            off = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_TOLERANCE)
            if off.size:
                j = self._quat_joints[int(off[0])]
                raise InvalidInputError(
                    f"{name}: the quaternion of {self.joint_type(self.joint_names[j])} joint "
                    f"{self.joint_names[j]!r} (q[{self._quat_index[off[0], 0]}:"
                    f"{self._quat_index[off[0], 0] + 4}]) has norm {norms[off[0]]:.9g}, not 1 "
                    f"(within {QUATERNION_TOLERANCE:g}); normalise it, or move with "
                    "Robot.integrate, which keeps quaternions unit"
                )
        return q

    def check_tangent(self, dq: np.ndarray, name: str = "dq") -> np.ndarray:
        """``dq`` as a float array of shape ``(nv,)``, finite, or :class:`InvalidInputError`."""
        dq = np.asarray(dq, dtype=float)
        if dq.shape != (self.nv,):
            raise InvalidInputError(
                f"{name} must have shape ({self.nv},) (one value per dof), got {dq.shape}"
            )
        if not np.all(np.isfinite(dq)):
            raise InvalidInputError(
                f"{name} has non-finite values at dofs {np.flatnonzero(~np.isfinite(dq))}"
            )
        return dq

    def describe(self) -> str:
        """One line per joint: its type, indices in ``q`` and in the tangent space, and
        its limits."""
        lines = [
            f"{'#':>3}  {'joint':<22} {'type':<6} {'q':>7} {'dofs':>7} {'lower':>8} {'upper':>8}"
        ]
        for i, joint in enumerate(self.joint_names):
            qpos, dofs = self.joint_qpos(joint), self.joint_dofs(joint)
            lower, upper = self.lower[qpos[0]], self.upper[qpos[0]]
            lines.append(
                f"{i:>3}  {joint:<22} {self.joint_type(joint):<6} {_span(qpos):>7} "
                f"{_span(dofs):>7} {lower:>8.3f} {upper:>8.3f}"
            )
        return "\n".join(lines)


def _span(indices: np.ndarray) -> str:
    return f"{indices[0]}" if indices.size == 1 else f"{indices[0]}-{indices[-1]}"
