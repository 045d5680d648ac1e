"""A robot loaded into MuJoCo, with pinocchio as the second opinion, and the frame
kinematics tasks use.

MuJoCo serves the control loop (mink's tasks run on it) and rendering, and defines
the configuration: ``q`` is MuJoCo's ``qpos``, in MuJoCo's joint order and conventions
(a free joint is a position then a unit quaternion w, x, y, z; a ball joint a unit
quaternion). Velocities and changes ``dq`` live in the tangent space, MuJoCo's
``qvel``, of size :attr:`Robot.nv`. pinocchio loads the same file wherever it can and
computes the same frames from the same ``q`` (converted, see
:mod:`chester_qp.model.pinocchio_view`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import InvalidInputError, check_name
from .frames import joint_chain, relative_jacobian, relative_position
from .loading import LoadedModel, Source, load_model, unique_name
from .pinocchio_view import PinocchioView, build_view
from .resources import models_dir

__all__ = ["Chester", "Robot"]

_JOINT_TYPES = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}
#: How far from 1 the norm of a free or ball joint's quaternion in ``q`` may be.
QUATERNION_TOLERANCE = 1e-6


def _names(kind: str, given: Sequence[str], taken: Sequence[str] = ()) -> list[str]:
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


def _span(indices: np.ndarray) -> str:
    return f"{indices[0]}" if indices.size == 1 else f"{indices[0]}-{indices[-1]}"


class Robot:
    """A robot model in MuJoCo (and in pinocchio where it can load it), with its
    joints, limits and frames.

    Parameters
    ----------
    source
        A URDF file, an MJCF file (a robot, or a whole scene with its floor, lights,
        mocap bodies, ``<include>`` elements and defaults), a ``mujoco.MjSpec`` (compiled
        from a copy) or a ``mujoco.MjModel`` (used as it is: the very object, nothing
        added, and no pinocchio model). See :mod:`chester_qp.model.loading`.
    floor_height
        Height of the ground plane added to the MuJoCo scene for rendering, or
        ``None`` for no floor. A model with a ground of its own gets none.
    package_dirs
        URDF only: folders where ``package://NAME/...`` meshes are looked for, before
        the file's own folder and its parents.
    floating_base
        URDF only: add a free joint ``"root_joint"`` at the root link (a URDF has no
        way to say its base floats).

    Attributes
    ----------
    nq, nv
        Sizes of ``q`` (MuJoCo's ``qpos``) and of the tangent space (``qvel``, ``dq``,
        Jacobian columns); equal unless the model has free or ball joints.
    joint_names
        Every joint, in MuJoCo's joint order; an unnamed joint is ``joint{i}`` (``i``
        its MuJoCo joint id), or ``joint{i}_1``, ... if that name is taken.
    lower, upper
        Limits of ``q``, shape ``(nq,)``: hinge and slide limits, ``±inf`` for free and
        ball coordinates and unlimited joints (read-only).
    dof_lower, dof_upper
        The same limits per dof of the tangent space, shape ``(nv,)``.
    dof_qpos
        ``(nv,)`` ints: the index in ``q`` of every hinge and slide dof, -1 for the
        dofs of ball and free joints.
    frame_names
        Every body but the world, then every site (an unnamed one is ``body{i}`` or
        ``site{i}``; a site named like a body gets ``_1``). ``"world"`` is a frame too.
    body_names
        Every MuJoCo body by id, the world (0) first.
    keyframe_names
        The model's keyframes (an unnamed one is ``key{i}``).
    mj_model, mj_data
        MuJoCo's model and a scratch ``MjData``.
    pin_model, pin_data
        pinocchio's model and data, or ``None`` where pinocchio could not load the
        model; :attr:`pin_error` then says why.
    pin_joint_map
        MuJoCo joint name to the pinocchio joint carrying it (empty without pinocchio).
    floor_geom
        Geom id of the floor (the one added, or the model's own plane or height
        field), or ``None``.
    added
        What loading added for rendering, by kind (``"floor"``, ``"texture"``,
        ``"material"``, ``"lights"``): the names.
    path, source_kind
        The source file, or ``None``; and ``"urdf"``, ``"mjcf"``, ``"mjspec"`` or
        ``"mjmodel"``.
    """

    def __init__(
        self,
        source: Source,
        floor_height: float | None = 0.0,
        package_dirs: Sequence[str | Path] = (),
        floating_base: bool = False,
    ) -> None:
        loaded = load_model(source, floor_height, package_dirs, floating_base)
        self.path: Path | None = loaded.path
        self.source_kind = loaded.kind
        self.added = loaded.added
        self.mj_model = m = loaded.model
        self.mj_data = mujoco.MjData(m)
        self._joint_tables()
        self._frame_tables()
        self._pinocchio(loaded)

    # -- loading ---------------------------------------------------------------------

    def _joint_tables(self) -> None:
        m = self.mj_model
        self.nq: int = int(m.nq)
        self.nv: int = int(m.nv)
        self.joint_names: list[str] = _names("joint", [m.joint(i).name for i in range(m.njnt)])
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
        self.keyframe_names: list[str] = _names("key", [m.key(i).name for i in range(m.nkey)])
        self._keyframe = {name: k for k, name in enumerate(self.keyframe_names)}

    def _frame_tables(self) -> None:
        m = self.mj_model
        self.body_names: list[str] = _names("body", [m.body(i).name for i in range(m.nbody)])
        site_names = _names("site", [m.site(i).name for i in range(m.nsite)], self.body_names)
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
        self._ancestors = self._joint_ancestors()
        grounds = np.flatnonzero(
            np.isin(m.geom_type, [mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD])
        )
        added_floor = self.added.get("floor")
        self.floor_geom: int | None = (
            int(m.geom(added_floor[0]).id)
            if added_floor
            else (int(grounds[0]) if grounds.size else None)
        )

    def _pinocchio(self, loaded: LoadedModel) -> None:
        self._pin: PinocchioView | None
        self._pin, self.pin_error = build_view(loaded, self.joint_names, self.body_names)
        self.pin_model: pin.Model | None = self._pin.model if self._pin else None
        self.pin_data: pin.Data | None = self._pin.data if self._pin else None
        self.pin_joint_map: dict[str, str] = dict(self._pin.joint_map) if self._pin else {}

    def _joint_ancestors(self) -> dict[str, frozenset[int]]:
        """For every frame, the dof indices of the joints that move it (its ancestors)."""
        return {
            name: frozenset(joint_chain(self.mj_model, body))
            for name, (body, _) in self._frames.items()
        }

    # -- joints ----------------------------------------------------------------------

    def _joint_id(self, name: str) -> int:
        check_name("joint", name, self._joint)
        return self._joint[name]

    def joint_type(self, name: str) -> str:
        """``"free"``, ``"ball"``, ``"slide"`` or ``"hinge"``."""
        return _JOINT_TYPES[int(self.mj_model.jnt_type[self._joint_id(name)])]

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
        return int(self.mj_model.jnt_qposadr[j])

    def joint_qpos(self, name: str) -> np.ndarray:
        """Indices in ``q`` of a joint's coordinates (7 free, 4 ball, 1 otherwise)."""
        j = self._joint_id(name)
        start = int(self.mj_model.jnt_qposadr[j])
        stop = int(self.mj_model.jnt_qposadr[j + 1]) if j + 1 < self.mj_model.njnt else self.nq
        return np.arange(start, stop)

    def joint_dofs(self, name: str) -> np.ndarray:
        """Indices in the tangent space (``dq``, Jacobian columns) of a joint's dofs
        (6 free: linear then angular, 3 ball, 1 otherwise)."""
        j = self._joint_id(name)
        start = int(self.mj_model.jnt_dofadr[j])
        stop = int(self.mj_model.jnt_dofadr[j + 1]) if j + 1 < self.mj_model.njnt else self.nv
        return np.arange(start, stop)

    # -- frames ----------------------------------------------------------------------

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
        to ``relative_to``: the frame's ancestors that are not also ancestors of the
        reference. For hinge and slide joints only, they are also indices in ``q``
        wherever :attr:`nq` equals :attr:`nv` and no ball or free joint precedes them."""
        self.body_id(frame)
        own = self._ancestors[frame]
        ref = self._ancestors[relative_to] if relative_to is not None else frozenset()
        if relative_to is not None:
            self.body_id(relative_to)
        return sorted(own - ref)

    # -- configurations --------------------------------------------------------------

    def q_neutral(self) -> np.ndarray:
        """MuJoCo's ``qpos0`` (0 for hinges and slides without ``ref``, identity
        quaternions), with every hinge and slide clipped into its limits."""
        return np.clip(self.mj_model.qpos0, self.lower, self.upper)

    def q_keyframe(self, name: str) -> np.ndarray:
        """The ``qpos`` of one of the model's keyframes (:attr:`keyframe_names`)."""
        check_name("keyframe", name, self._keyframe, show_all=True)
        return self.mj_model.key_qpos[self._keyframe[name]].copy()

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

    def _check_tangent(self, dq: np.ndarray, name: str) -> np.ndarray:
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

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q`` moved by the tangent vector ``dq`` (``mj_integratePos`` with dt 1):
        ``q + dq`` on hinges and slides, quaternions turned by ``dq``'s rotation vector
        (in the joint's own frame) and kept unit, free positions moved by the world
        vector."""
        out = self.check_configuration(q).copy()
        mujoco.mj_integratePos(self.mj_model, out, self._check_tangent(dq, "dq"), 1.0)
        return out

    def difference(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """The ``dq`` that :meth:`integrate` maps ``q_from`` to ``q_to``
        (``mj_differentiatePos`` with dt 1), shape ``(nv,)``."""
        dq = np.zeros(self.nv)
        mujoco.mj_differentiatePos(
            self.mj_model,
            dq,
            1.0,
            self.check_configuration(q_from, "q_from"),
            self.check_configuration(q_to, "q_to"),
        )
        return dq

    def to_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """pinocchio's configuration for ``q`` (quaternions x, y, z, w; continuous
        joints cos, sin); :class:`InvalidInputError` where pinocchio has no model."""
        return self._pinocchio_view().configuration(self.check_configuration(q))

    def from_pinocchio(self, q_pin: np.ndarray) -> np.ndarray:
        """``q`` for a pinocchio configuration (the inverse of :meth:`to_pinocchio`)."""
        view = self._pinocchio_view()
        q_pin = np.asarray(q_pin, dtype=float)
        if q_pin.shape != (view.model.nq,):
            raise InvalidInputError(
                f"q_pin must have shape ({view.model.nq},) (pinocchio's nq), got {q_pin.shape}"
            )
        return view.mujoco_configuration(q_pin)

    def _pinocchio_view(self) -> PinocchioView:
        if self._pin is None:
            raise InvalidInputError(
                f"pinocchio has no model of this robot ({self.pin_error}); valid "
                "choices here: backend='mujoco'"
            )
        return self._pin

    # -- kinematics ------------------------------------------------------------------

    def _mj_forward(self, q: np.ndarray) -> mujoco.MjData:
        data = self.mj_data
        data.qpos[:] = self.check_configuration(q)
        mujoco.mj_kinematics(self.mj_model, data)
        mujoco.mj_comPos(self.mj_model, data)
        return data

    def _world_pose(self, data: mujoco.MjData, frame: str) -> tuple[np.ndarray, np.ndarray]:
        body, offset = self._frames[frame]
        p, R = data.xpos[body], data.xmat[body].reshape(3, 3)
        if offset is None:
            return p, R
        return p + R @ offset[0], R @ offset[1]

    def frame_pose(
        self, q: np.ndarray, frame: str, relative_to: str | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` and rotation ``(3, 3)`` of ``frame`` (a body or a site) in
        ``relative_to``; ``relative_to=None`` means the world frame."""
        self._frame(frame)
        ref = self._frame(relative_to)[0] if relative_to is not None else 0
        data = self._mj_forward(q)
        p, R = self._world_pose(data, frame)
        if relative_to is None:
            p_ref, R_ref = data.xpos[ref], data.xmat[ref].reshape(3, 3)
        else:
            p_ref, R_ref = self._world_pose(data, relative_to)
        return relative_position(p, p_ref, R_ref), R_ref.T @ R

    def frame_position(
        self,
        q: np.ndarray,
        frame: str,
        relative_to: str | None = None,
        backend: str = "mujoco",
    ) -> np.ndarray:
        """Position of a frame's origin, shape ``(3,)``, in the ``relative_to`` frame.

        Parameters
        ----------
        q
            Configuration (MuJoCo's ``qpos``).
        frame, relative_to
            Frame names (bodies or sites, :attr:`frame_names`); ``relative_to=None``
            is the world.
        backend
            ``"mujoco"`` or ``"pinocchio"``: which library computes it.
            ``"pinocchio"`` raises :class:`InvalidInputError` where pinocchio has no
            model (:attr:`pin_error`) or no body of the frame's body's name.
        """
        check_name("kinematics backend", backend, ("mujoco", "pinocchio"), show_all=True)
        if backend == "mujoco":
            return self.frame_pose(q, frame, relative_to)[0]
        q = self.check_configuration(q)
        self._frame(frame)
        if relative_to is not None:
            self._frame(relative_to)
        oMf = self._pinocchio_view().placements(q)
        p, _ = self._pin_pose(oMf, frame)
        if relative_to is None:
            return p
        p_ref, R_ref = self._pin_pose(oMf, relative_to)
        return relative_position(p, p_ref, R_ref)

    def _pin_pose(self, oMf: list[pin.SE3], frame: str) -> tuple[np.ndarray, np.ndarray]:
        body, offset = self._frames[frame]
        view = self._pinocchio_view()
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

    def _jacobian(
        self, data: mujoco.MjData, frame: str, rotation: bool
    ) -> tuple[np.ndarray, np.ndarray | None]:
        m = self.mj_model
        body, offset = self._frames[frame]
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv)) if rotation else None
        if offset is None:
            mujoco.mj_jacBody(m, data, jacp, jacr, body)
        else:
            mujoco.mj_jac(m, data, jacp, jacr, self._world_pose(data, frame)[0], body)
        return jacp, jacr

    def frame_jacobian(
        self, q: np.ndarray, frame: str, relative_to: str | None = None
    ) -> np.ndarray:
        r"""Jacobian ``(3, nv)`` of :meth:`frame_position` with respect to the tangent
        space (``dq``, as :meth:`integrate` takes it).

        .. math:: J = \partial\, {}^{ref}p_{frame} / \partial q

        the velocity of the frame's origin seen from (and expressed in) ``relative_to``.
        """
        self._frame(frame)
        ref = self._frame(relative_to)[0] if relative_to is not None else 0
        data = self._mj_forward(q)
        jacp, _ = self._jacobian(data, frame, rotation=False)
        if relative_to is None or (ref == 0 and self._frames[relative_to][1] is None):
            return jacp
        jacp_ref, jacr_ref = self._jacobian(data, relative_to, rotation=True)
        assert jacr_ref is not None
        p, _ = self._world_pose(data, frame)
        p_ref, R_ref = self._world_pose(data, relative_to)
        return relative_jacobian(p, jacp, p_ref, R_ref, jacp_ref, jacr_ref)

    def describe(self) -> str:
        """A plain-text table of the joints (type, indices, limits) and frames."""
        name = self.path.name if self.path is not None else self.source_kind
        lines = [
            f"robot {name}: {len(self.joint_names)} joints (nq {self.nq}, nv {self.nv}), "
            f"{len(self.frame_names)} frames"
        ]
        lines.append(
            f"{'#':>3}  {'joint':<22} {'type':<6} {'q':>7} {'dofs':>7} {'lower':>8} {'upper':>8}"
        )
        for i, joint in enumerate(self.joint_names):
            qpos, dofs = self.joint_qpos(joint), self.joint_dofs(joint)
            lower, upper = self.lower[qpos[0]], self.upper[qpos[0]]
            lines.append(
                f"{i:>3}  {joint:<22} {self.joint_type(joint):<6} {_span(qpos):>7} "
                f"{_span(dofs):>7} {lower:>8.3f} {upper:>8.3f}"
            )
        if self.keyframe_names:
            lines.append("keyframes: " + ", ".join(self.keyframe_names))
        lines.append("frames: " + ", ".join(self.frame_names))
        return "\n".join(lines)


class Chester(Robot):
    """Chester, the snowboarding SpotMicro, from the shipped ``models/chester.urdf``.

    Parameters
    ----------
    floor_height
        Height of the rendering floor in the world frame (see :class:`Robot`).
    """

    LEGS = ("front_left", "front_right", "rear_left", "rear_right")

    def __init__(self, floor_height: float | None = 0.0) -> None:
        super().__init__(models_dir() / "chester.urdf", floor_height=floor_height)
