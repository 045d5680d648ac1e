"""pinocchio's model of a robot loaded through MuJoCo: the second opinion.

pinocchio reads the same description MuJoCo did: a URDF as it is, with a free-flyer
root exactly when MuJoCo's model has a free joint at the URDF's root link (see
``Robot(..., floating_base=True)``); an MJCF file in its own words, ``<include>`` elements
inlined (pinocchio does not follow them), or else MuJoCo's XML of the compiled model
(``MjSpec.to_xml``, which rounds numbers to 6 digits; the only way for an ``MjSpec``
source). Its joints are matched to MuJoCo's by name: a MuJoCo joint to the pinocchio
joint of the same name, else (an unnamed joint, or several joints in one body, which
pinocchio makes one composite joint) to the joint that moves the pinocchio body of the
MuJoCo body's name. Bodies are matched by name too; pinocchio leaves mocap bodies out.
Configurations are then converted coordinate by coordinate:

=============  ===========================  ===========================================
MuJoCo joint   MuJoCo ``qpos``              pinocchio ``q``
=============  ===========================  ===========================================
free           x, y, z, qw, qx, qy, qz      x, y, z, qx, qy, qz, qw (``FreeFlyer``)
ball           qw, qx, qy, qz               qx, qy, qz, qw (``Spherical``)
hinge          θ                            θ, or cos θ, sin θ (an unbounded revolute,
                                            pinocchio's URDF ``continuous``)
slide          x                            x
=============  ===========================  ===========================================

Tangent vectors agree on hinges, slides and ball joints (the angular velocity in the
joint's frame), but not on free joints: MuJoCo's first three dofs of a free joint are
the velocity of the body's origin in the world frame, pinocchio's in the body's frame.

A model pinocchio cannot load, whose joints do not match, or whose bodies pinocchio
places differently from MuJoCo (checked at two configurations when loading) gets no
view: :func:`build_view` says why instead.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from .loading import LoadedModel

__all__ = ["PinocchioView", "build_view"]

_FREE, _BALL, _SLIDE, _HINGE = (
    mujoco.mjtJoint.mjJNT_FREE,
    mujoco.mjtJoint.mjJNT_BALL,
    mujoco.mjtJoint.mjJNT_SLIDE,
    mujoco.mjtJoint.mjJNT_HINGE,
)
# pinocchio joint models (by short name) for each MuJoCo joint type.
_PIN_TYPES = {
    int(_FREE): {"JointModelFreeFlyer"},
    int(_BALL): {"JointModelSpherical"},
    int(_SLIDE): {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"},
    int(_HINGE): {
        "JointModelRX",
        "JointModelRY",
        "JointModelRZ",
        "JointModelRevoluteUnaligned",
        "JointModelRUBX",
        "JointModelRUBY",
        "JointModelRUBZ",
        "JointModelRevoluteUnboundedUnaligned",
    },
}
# How far pinocchio may place a body from MuJoCo when loading (m, and rotation-matrix
# entries): far above round-off, far below any modelling difference.
_AGREEMENT = 1e-6


class _Mismatch(Exception):
    """pinocchio's model is not MuJoCo's; the message says where."""


class PinocchioView:
    """pinocchio's model and data, and the map between its joints and MuJoCo's.

    Parameters
    ----------
    model
        The pinocchio model.
    mj_model
        The MuJoCo model it must match.
    joint_names, body_names
        The names chester_qp gives MuJoCo's joints and bodies (by id).

    Attributes
    ----------
    joint_map
        MuJoCo joint name to the name of the pinocchio joint that carries it (for
        several MuJoCo joints of one body, pinocchio's composite joint).
    body_frames
        MuJoCo body id to the pinocchio ``BODY`` frame of the same name (0 to the
        universe).
    """

    def __init__(
        self,
        model: pin.Model,
        mj_model: mujoco.MjModel,
        joint_names: list[str],
        body_names: list[str],
    ) -> None:
        self.model = model
        self.data = model.createData()
        body_frames = {
            f.name: i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY
        }
        self.body_frames: dict[int, int] = {0: 0}
        for b in range(1, mj_model.nbody):
            name = mj_model.body(b).name
            if name and name in body_frames:
                self.body_frames[b] = body_frames[name]
        self.joint_map: dict[str, str] = {}
        copy_pin: list[int] = []
        copy_mj: list[int] = []
        circle_pin: list[int] = []
        circle_mj: list[int] = []
        quat_pin: list[int] = []
        quat_mj: list[int] = []
        used: set[int] = set()
        for b in range(1, mj_model.nbody):
            first, count = int(mj_model.body_jntadr[b]), int(mj_model.body_jntnum[b])
            if count == 0:
                continue
            joints = list(range(first, first + count))
            pin_joint = self._pin_joint(model, mj_model, joints, body_frames, joint_names, b)
            if pin_joint in used:
                raise _Mismatch(
                    f"pinocchio joint {model.names[pin_joint]!r} matches two MuJoCo bodies"
                )
            used.add(pin_joint)
            jmodel = model.joints[pin_joint]
            parts = (
                list(jmodel.extract().joints)
                if jmodel.shortname() == "JointModelComposite"
                else [jmodel]
            )
            if len(parts) != count:
                raise _Mismatch(
                    f"MuJoCo body {body_names[b]!r} has {count} joint(s), pinocchio's joint "
                    f"{model.names[pin_joint]!r} {len(parts)}"
                )
            for j, part in zip(joints, parts):
                kind = int(mj_model.jnt_type[j])
                if part.shortname() not in _PIN_TYPES[kind]:
                    raise _Mismatch(
                        f"MuJoCo joint {joint_names[j]!r} is a {_KIND[kind]} joint, "
                        f"pinocchio's {part.shortname()}"
                    )
                self.joint_map[joint_names[j]] = str(model.names[pin_joint])
                a, p = int(mj_model.jnt_qposadr[j]), int(part.idx_q)
                if kind == _FREE:
                    copy_pin += [p, p + 1, p + 2]
                    copy_mj += [a, a + 1, a + 2]
                    quat_pin.append(p + 3)
                    quat_mj.append(a + 3)
                elif kind == _BALL:
                    quat_pin.append(p)
                    quat_mj.append(a)
                elif part.nq == 2:
                    circle_pin.append(p)
                    circle_mj.append(a)
                else:
                    copy_pin.append(p)
                    copy_mj.append(a)
        extra = [str(model.names[j]) for j in range(1, model.njoints) if j not in used]
        if extra:
            raise _Mismatch(f"pinocchio has joints MuJoCo's model has not: {extra}")
        self._nq_mujoco = int(mj_model.nq)
        self._copy = (np.array(copy_pin, dtype=int), np.array(copy_mj, dtype=int))
        self._circle = (np.array(circle_pin, dtype=int), np.array(circle_mj, dtype=int))
        # MuJoCo's w, x, y, z to pinocchio's x, y, z, w.
        self._quat = (
            np.array(quat_pin, dtype=int)[:, None] + np.arange(4),
            np.array(quat_mj, dtype=int)[:, None] + np.array([1, 2, 3, 0]),
        )

    @staticmethod
    def _pin_joint(
        model: pin.Model,
        mj_model: mujoco.MjModel,
        joints: list[int],
        body_frames: dict[str, int],
        joint_names: list[str],
        body: int,
    ) -> int:
        """The pinocchio joint that carries MuJoCo's ``joints`` (those of ``body``)."""
        name = mj_model.joint(joints[0]).name
        if len(joints) == 1 and name and model.existJointName(name):
            return int(model.getJointId(name))
        body_name = mj_model.body(body).name
        if body_name in body_frames:
            joint = int(model.frames[body_frames[body_name]].parentJoint)
            # The joint must move this body and not already its parent.
            parent = mj_model.body(int(mj_model.body_parentid[body])).name
            above = model.frames[body_frames[parent]].parentJoint if parent in body_frames else 0
            if joint != above:
                return joint
        raise _Mismatch(
            f"pinocchio has no joint for MuJoCo joint(s) "
            f"{[joint_names[j] for j in joints]} (body {body_name!r})"
        )

    def configuration(self, qpos: np.ndarray) -> np.ndarray:
        """pinocchio's ``q`` for MuJoCo's ``qpos`` (see the module's table)."""
        q = np.empty(self.model.nq)
        q[self._copy[0]] = qpos[self._copy[1]]
        angles = qpos[self._circle[1]]
        q[self._circle[0]] = np.cos(angles)
        q[self._circle[0] + 1] = np.sin(angles)
        q[self._quat[0]] = qpos[self._quat[1]]
        return q

    def mujoco_configuration(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's ``qpos`` for pinocchio's ``q`` (the inverse of :meth:`configuration`)."""
        qpos = np.empty(self._nq_mujoco)
        qpos[self._copy[1]] = q[self._copy[0]]
        qpos[self._circle[1]] = np.arctan2(q[self._circle[0] + 1], q[self._circle[0]])
        qpos[self._quat[1]] = q[self._quat[0]]
        return qpos

    def placements(self, qpos: np.ndarray) -> list[pin.SE3]:
        """World placement of every frame of pinocchio's model at MuJoCo's ``qpos``."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(qpos))
        return self.data.oMf

    def check_agreement(self, mj_model: mujoco.MjModel, body_names: list[str]) -> None:
        """Raise :class:`_Mismatch` unless both place every shared body alike, at
        ``qpos0`` and at a configuration away from it."""
        data = mujoco.MjData(mj_model)
        dq = 0.3 * np.sin(1.0 + np.arange(mj_model.nv))
        away = mj_model.qpos0.copy()
        mujoco.mj_integratePos(mj_model, away, dq, 1.0)
        for qpos in (mj_model.qpos0.copy(), away):
            data.qpos[:] = qpos
            mujoco.mj_kinematics(mj_model, data)
            oMf = self.placements(qpos)
            for body, frame in self.body_frames.items():
                placement = oMf[frame]
                gap = max(
                    float(np.max(np.abs(placement.translation - data.xpos[body]))),
                    float(np.max(np.abs(placement.rotation - data.xmat[body].reshape(3, 3)))),
                )
                if gap > _AGREEMENT:
                    raise _Mismatch(
                        f"pinocchio places body {body_names[body]!r} {gap:.2g} away from "
                        f"MuJoCo at qpos {np.array2string(qpos, precision=3)}"
                    )


_KIND = {int(_FREE): "free", int(_BALL): "ball", int(_SLIDE): "slide", int(_HINGE): "hinge"}


def _root_free_joint(mj_model: mujoco.MjModel) -> str | None:
    """Name of a free joint on a child of the world, if the model has one."""
    for j in range(mj_model.njnt):
        if mj_model.jnt_type[j] == _FREE and mj_model.body_parentid[mj_model.jnt_bodyid[j]] == 0:
            return str(mj_model.joint(j).name)
    return None


def _flat_mjcf(path: Path) -> str:
    r"""The MJCF file at ``path`` as one document in its own words (full precision):
    ``<include>`` elements inlined, repeated top-level sections merged (pinocchio reads one
    of each) and asset folders made absolute."""
    base = path.resolve().parent

    def inline(element: ET.Element, folder: Path) -> None:
        for index, child in reversed(list(enumerate(element))):
            if child.tag != "include":
                inline(child, folder)
                continue
            name = child.get("file", "")
            # MuJoCo takes include paths relative to the main file (older releases)
            # or to the including one.
            found = next(p for p in (base / name, folder / name) if p.is_file())
            included = ET.parse(found).getroot()
            inline(included, found.parent)
            element.remove(child)
            for offset, part in enumerate(included):
                element.insert(index + offset, part)

    root = ET.parse(path).getroot()
    inline(root, base)
    sections: dict[str, ET.Element] = {}
    for child in list(root):
        if child.tag in sections:
            sections[child.tag].attrib.update(child.attrib)
            sections[child.tag].extend(list(child))
            root.remove(child)
        else:
            sections[child.tag] = child
    compiler = sections.get("compiler")
    if compiler is None:
        compiler = ET.SubElement(root, "compiler")
    for key in ("meshdir", "texturedir", "assetdir"):
        folder = compiler.get(key)
        if folder is not None:
            compiler.set(key, str(base / folder))
    if compiler.get("meshdir") is None and compiler.get("assetdir") is None:
        compiler.set("meshdir", str(base))
    return ET.tostring(root, encoding="unicode")


def _sources(loaded: LoadedModel) -> list[tuple[str, Callable[[], pin.Model]]]:
    """The ways pinocchio may read the model, the most faithful first."""
    path = loaded.path
    if loaded.kind == "urdf":
        assert path is not None
        root = _root_free_joint(loaded.model) if loaded.floating_base else None
        if root is not None:
            free = pin.JointModelFreeFlyer()
            return [("the URDF", lambda: pin.buildModelFromUrdf(str(path), free, root))]
        return [("the URDF", lambda: pin.buildModelFromUrdf(str(path)))]
    spec = loaded.spec
    assert spec is not None
    sources = [("MuJoCo's XML of the model", lambda: _read_mjcf(spec.to_xml()))]
    if path is not None:
        # MuJoCo writes numbers to 6 digits, so the file's own text comes first.
        sources.insert(0, ("the MJCF file", lambda: _read_mjcf(_flat_mjcf(path))))
    return sources


def _read_mjcf(text: str) -> pin.Model:
    # pinocchio reads MJCF from a file; the text goes to a private one.
    with tempfile.TemporaryDirectory(prefix="chester_qp_") as folder:
        path = Path(folder) / "model.xml"
        path.write_text(text)
        return pin.buildModelFromMJCF(str(path))


def build_view(
    loaded: LoadedModel, joint_names: list[str], body_names: list[str]
) -> tuple[PinocchioView | None, str | None]:
    """pinocchio's view of ``loaded``, or ``None`` and the reason it has none.

    The first of the model's sources (:func:`_sources`) that pinocchio loads, whose
    joints match MuJoCo's and whose bodies it places where MuJoCo does, is used.
    """
    if loaded.kind == "mjmodel":
        return None, (
            "the robot was given as a mujoco.MjModel, which pinocchio cannot read; give "
            "its URDF or MJCF file for pinocchio's second opinion"
        )
    reasons = []
    for what, read in _sources(loaded):
        try:
            model = read()
        except Exception as error:  # pinocchio raises several types, all final here
            reasons.append(f"pinocchio cannot load {what}: {type(error).__name__}: {error}")
            continue
        try:
            view = PinocchioView(model, loaded.model, joint_names, body_names)
            view.check_agreement(loaded.model, body_names)
        except _Mismatch as error:
            reasons.append(f"pinocchio's model from {what} differs from MuJoCo's: {error}")
            continue
        return view, None
    return None, "; ".join(reasons)
