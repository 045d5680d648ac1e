"""A robot loaded into both MuJoCo and pinocchio, with the frame kinematics tasks use.

MuJoCo serves the control loop (mink's tasks run on it) and rendering; pinocchio is
the independent second opinion and the model pink works on. Both see the same joints
in the same order, so a configuration ``q`` means the same thing to both.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import InvalidInputError, check_name
from .frames import joint_chain, relative_jacobian, relative_position
from .resources import models_dir

__all__ = ["Chester", "Robot"]

# Visual geoms of a URDF come in as group 1; collision shapes as group 0. Collision
# shapes are kept for distance queries but hidden from the renderer.
_COLLISION_GROUP = 3
_VIRTUAL_MASS = 1e-5


class Robot:
    """A kinematic tree of 1-dof joints loaded from a URDF into MuJoCo and pinocchio.

    Parameters
    ----------
    urdf
        Path of the URDF file.
    floor_height
        Height of the ground plane added to the MuJoCo scene (rendering only), or
        ``None`` for no floor.

    Attributes
    ----------
    joint_names
        The moving joints, in the order of ``q`` (the order of the URDF's tree).
    lower, upper
        Position limits of those joints.
    frame_names
        Every link of the model; each is a MuJoCo body and a pinocchio frame.
    mj_model, pin_model
        The raw MuJoCo and pinocchio models.
    """

    def __init__(self, urdf: str | Path, floor_height: float | None = 0.0) -> None:
        self.urdf_path = Path(urdf)
        if not self.urdf_path.is_file():
            raise InvalidInputError(f"robot description {str(self.urdf_path)!r} does not exist")
        self.mj_model = self._load_mujoco(self.urdf_path, floor_height)
        self.mj_data = mujoco.MjData(self.mj_model)
        self.pin_model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.pin_data = self.pin_model.createData()

        m = self.mj_model
        if m.nq != m.nv or np.any(
            (m.jnt_type != mujoco.mjtJoint.mjJNT_HINGE)
            & (m.jnt_type != mujoco.mjtJoint.mjJNT_SLIDE)
        ):
            raise InvalidInputError(
                f"{self.urdf_path.name}: only revolute and prismatic joints are supported"
            )
        self.joint_names: list[str] = [m.joint(i).name for i in range(m.njnt)]
        pin_names = list(self.pin_model.names)[1:]
        if pin_names != self.joint_names:
            raise InvalidInputError(
                f"{self.urdf_path.name}: MuJoCo and pinocchio order the joints differently"
            )
        self._joint_index = {name: i for i, name in enumerate(self.joint_names)}
        # A joint without limits has range (0, 0) in MuJoCo: it is unbounded.
        limited = m.jnt_limited.astype(bool)
        self.lower: np.ndarray = np.where(limited, m.jnt_range[:, 0], -np.inf)
        self.upper: np.ndarray = np.where(limited, m.jnt_range[:, 1], np.inf)
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self.frame_names: list[str] = [m.body(i).name for i in range(1, m.nbody)]
        self._body_id = {name: i for i, name in enumerate([m.body(0).name, *self.frame_names])}
        self._pin_frame_id = {
            f.name: i for i, f in enumerate(self.pin_model.frames) if f.type == pin.FrameType.BODY
        }
        self._ancestors = self._joint_ancestors()

    # -- loading ---------------------------------------------------------------------

    @staticmethod
    def _load_mujoco(urdf: Path, floor_height: float | None) -> mujoco.MjModel:
        spec = mujoco.MjSpec.from_file(str(urdf))
        for body in spec.bodies:
            # MuJoCo refuses moving bodies without mass; the virtual links of the
            # world and base chain get a negligible one.
            if body.name != "world" and body.mass <= 0.0 and not body.explicitinertial:
                body.mass = _VIRTUAL_MASS
                body.inertia = [_VIRTUAL_MASS * 1e-3] * 3
                body.explicitinertial = True
        for geom in spec.geoms:
            if geom.contype != 0 or geom.conaffinity != 0:
                geom.group = _COLLISION_GROUP
        world = spec.worldbody
        spec.add_texture(
            name="grid",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            rgb1=[0.82, 0.86, 0.9],
            rgb2=[0.7, 0.75, 0.8],
            width=512,
            height=512,
        )
        spec.add_material(name="floor", textures=["", "grid"], texrepeat=[8, 8], reflectance=0.1)
        if floor_height is not None:
            world.add_geom(
                name="floor",
                type=mujoco.mjtGeom.mjGEOM_PLANE,
                size=[0, 0, 0.05],
                pos=[0, 0, floor_height],
                material="floor",
                contype=0,
                conaffinity=0,
            )
        world.add_light(
            name="sun",
            pos=[0, 0, 4],
            dir=[0, 0.3, -1],
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        )
        world.add_light(name="fill", pos=[2, -2, 3], dir=[-1, 1, -1.5], diffuse=[0.4, 0.4, 0.4])
        # A dim headlight: the scene's own lights do the work, and a bright one
        # washes the pale floor out to white.
        spec.visual.headlight.ambient = [0.1, 0.1, 0.1]
        spec.visual.headlight.diffuse = [0.1, 0.1, 0.1]
        spec.visual.headlight.specular = [0.05, 0.05, 0.05]
        spec.visual.quality.shadowsize = 1024
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 720
        return spec.compile()

    def _joint_ancestors(self) -> dict[str, frozenset[int]]:
        """For every frame, the indices of the joints that move it (its ancestors)."""
        # Every joint has one dof, so dof indices are joint indices.
        return {
            name: frozenset(joint_chain(self.mj_model, body))
            for name, body in self._body_id.items()
        }

    # -- names -----------------------------------------------------------------------

    @property
    def nq(self) -> int:
        """Number of joints (the length of ``q``)."""
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        """Index in ``q`` of a joint; :class:`UnknownNameError` for an unknown name."""
        check_name("joint", name, self._joint_index)
        return self._joint_index[name]

    def body_id(self, frame: str) -> int:
        """MuJoCo body id of a frame; :class:`UnknownNameError` for an unknown name."""
        check_name("frame", frame, self._body_id)
        return self._body_id[frame]

    def moving_joints(self, frame: str, relative_to: str | None = None) -> list[int]:
        """Indices of the joints that can move ``frame`` relative to ``relative_to``.

        They are the frame's ancestors that are not also ancestors of the reference.
        """
        self.body_id(frame)
        own = self._ancestors[frame]
        ref = self._ancestors[relative_to] if relative_to is not None else frozenset()
        if relative_to is not None:
            self.body_id(relative_to)
        return sorted(own - ref)

    def q_neutral(self) -> np.ndarray:
        """The configuration with every joint at 0, clipped into its limits."""
        return np.clip(np.zeros(self.nq), self.lower, self.upper)

    def check_configuration(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        """Return ``q`` as a float array, or raise if its length or values are wrong."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise InvalidInputError(
                f"{name} must have shape ({self.nq},) (one value per joint), got {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            raise InvalidInputError(f"{name} has non-finite values at joints {bad}")
        return q

    # -- kinematics ------------------------------------------------------------------

    def _mj_forward(self, q: np.ndarray) -> mujoco.MjData:
        data = self.mj_data
        data.qpos[:] = self.check_configuration(q)
        mujoco.mj_kinematics(self.mj_model, data)
        mujoco.mj_comPos(self.mj_model, data)
        return data

    def frame_pose(
        self, q: np.ndarray, frame: str, relative_to: str | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` and rotation ``(3, 3)`` of ``frame`` in ``relative_to``.

        ``relative_to=None`` means the world frame.
        """
        body = self.body_id(frame)
        ref = self.body_id(relative_to) if relative_to is not None else 0
        data = self._mj_forward(q)
        R_ref = data.xmat[ref].reshape(3, 3)
        p = relative_position(data.xpos[body], data.xpos[ref], R_ref)
        return p, R_ref.T @ data.xmat[body].reshape(3, 3)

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
            Configuration, one value per joint in the order of :attr:`joint_names`.
        frame, relative_to
            Frame names (links of the model); ``relative_to=None`` is the world.
        backend
            ``"mujoco"`` or ``"pinocchio"``: which library computes it.
        """
        check_name("kinematics backend", backend, ("mujoco", "pinocchio"), show_all=True)
        if backend == "mujoco":
            return self.frame_pose(q, frame, relative_to)[0]
        q = self.check_configuration(q)
        self.body_id(frame)
        if relative_to is not None:
            self.body_id(relative_to)
        pin.framesForwardKinematics(self.pin_model, self.pin_data, q)
        placement = self.pin_data.oMf[self._pin_frame_id[frame]]
        if relative_to is None:
            return placement.translation.copy()
        ref = self.pin_data.oMf[self._pin_frame_id[relative_to]]
        return relative_position(placement.translation, ref.translation, ref.rotation)

    def frame_jacobian(
        self, q: np.ndarray, frame: str, relative_to: str | None = None
    ) -> np.ndarray:
        r"""Jacobian ``(3, nq)`` of :meth:`frame_position` with respect to ``q``.

        .. math:: J = \partial\, {}^{ref}p_{frame} / \partial q

        the velocity of the frame's origin seen from (and expressed in) ``relative_to``.
        """
        body = self.body_id(frame)
        ref = self.body_id(relative_to) if relative_to is not None else 0
        data = self._mj_forward(q)
        m = self.mj_model
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacBody(m, data, jacp, None, body)
        if ref == 0:
            return jacp
        jacp_ref = np.zeros((3, m.nv))
        jacr_ref = np.zeros((3, m.nv))
        mujoco.mj_jacBody(m, data, jacp_ref, jacr_ref, ref)
        return relative_jacobian(
            data.xpos[body], jacp, data.xpos[ref], data.xmat[ref].reshape(3, 3), jacp_ref, jacr_ref
        )

    def describe(self) -> str:
        """A plain-text table of the joints (with limits) and frames."""
        lines = [f"robot {self.urdf_path.name}: {self.nq} joints, {len(self.frame_names)} frames"]
        lines.append(f"{'#':>3}  {'joint':<22} {'type':<10} {'lower':>8} {'upper':>8}")
        for i, name in enumerate(self.joint_names):
            kind = (
                "prismatic"
                if self.mj_model.jnt_type[i] == mujoco.mjtJoint.mjJNT_SLIDE
                else "revolute"
            )
            lines.append(
                f"{i:>3}  {name:<22} {kind:<10} {self.lower[i]:>8.3f} {self.upper[i]:>8.3f}"
            )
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
