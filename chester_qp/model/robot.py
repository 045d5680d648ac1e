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
from .frame_lookup import FrameLookup
from .joints import QUATERNION_TOLERANCE, JointTable, element_names
from .kinematics import FrameKinematics
from .loading import LoadedModel, Source, load_model
from .pinocchio_view import PinocchioView, build_view
from .resources import models_dir

__all__ = ["QUATERNION_TOLERANCE", "Chester", "Robot"]


class Robot(FrameLookup):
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
    mj_model
        MuJoCo's model.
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
        self._joint_tables()
        self._frame_tables(m)
        self._floor()
        self._pinocchio(loaded)
        self._kinematics = FrameKinematics(m, self._frames, self.body_names)

    # -- loading ---------------------------------------------------------------------

    def _joint_tables(self) -> None:
        m = self.mj_model
        self.joints = joints = JointTable(m)
        self.nq, self.nv = joints.nq, joints.nv
        self.joint_names: list[str] = joints.joint_names
        self.lower, self.upper = joints.lower, joints.upper
        self.dof_lower, self.dof_upper = joints.dof_lower, joints.dof_upper
        self.dof_qpos: np.ndarray = joints.dof_qpos
        self.keyframe_names = element_names("key", [m.key(i).name for i in range(m.nkey)])
        self._keyframe = {name: k for k, name in enumerate(self.keyframe_names)}

    def _floor(self) -> None:
        m = self.mj_model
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

    # -- joints ----------------------------------------------------------------------

    def joint_type(self, name: str) -> str:
        """``"free"``, ``"ball"``, ``"slide"`` or ``"hinge"``."""
        return self.joints.joint_type(name)

    def joint_index(self, name: str) -> int:
        """Index in ``q`` of a hinge or slide joint (:meth:`JointTable.joint_index`)."""
        return self.joints.joint_index(name)

    def joint_qpos(self, name: str) -> np.ndarray:
        """Indices in ``q`` of a joint's coordinates (7 free, 4 ball, 1 otherwise)."""
        return self.joints.joint_qpos(name)

    def joint_dofs(self, name: str) -> np.ndarray:
        """Indices in the tangent space of a joint's dofs (6 free, 3 ball, 1 otherwise)."""
        return self.joints.joint_dofs(name)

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
        """``q`` as a float array, or :class:`InvalidInputError` naming what is wrong
        (:meth:`JointTable.check_configuration`)."""
        return self.joints.check_configuration(q, name)

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``q`` moved by the tangent vector ``dq`` (``mj_integratePos`` with dt 1):
        ``q + dq`` on hinges and slides, quaternions turned by ``dq``'s rotation vector
        (in the joint's own frame) and kept unit, free positions moved by the world
        vector."""
        out = self.check_configuration(q).copy()
        mujoco.mj_integratePos(self.mj_model, out, self.joints.check_tangent(dq), 1.0)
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

    def frame_pose(
        self, q: np.ndarray, frame: str, relative_to: str | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` and rotation ``(3, 3)`` of ``frame`` (a body or a site) in
        ``relative_to``; ``relative_to=None`` means the world frame."""
        self._check_frames(frame, relative_to)
        return self._kinematics.pose(self.check_configuration(q), frame, relative_to)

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
        self._check_frames(frame, relative_to)
        q = self.check_configuration(q)
        return self._kinematics.pinocchio_position(self._pinocchio_view(), q, frame, relative_to)

    def frame_jacobian(
        self, q: np.ndarray, frame: str, relative_to: str | None = None
    ) -> np.ndarray:
        r"""Jacobian ``(3, nv)`` of :meth:`frame_position` with respect to the tangent
        space (``dq``, as :meth:`integrate` takes it).

        .. math:: J = \partial\, {}^{ref}p_{frame} / \partial q

        the velocity of the frame's origin seen from (and expressed in) ``relative_to``.
        """
        self._check_frames(frame, relative_to)
        return self._kinematics.jacobian(self.check_configuration(q), frame, relative_to)

    def describe(self) -> str:
        """A plain-text table of the joints (type, indices, limits) and frames."""
        name = self.path.name if self.path is not None else self.source_kind
        lines = [
            f"robot {name}: {len(self.joint_names)} joints (nq {self.nq}, nv {self.nv}), "
            f"{len(self.frame_names)} frames",
            self.joints.describe(),
        ]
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
