"""From what a user gives :class:`~chester_qp.Robot` to a compiled MuJoCo model.

A source is

- a URDF file (``.urdf``, or any XML file whose root element is ``<robot>``): read
  through :func:`~chester_qp.model.urdf.prepare_urdf` (``package://`` meshes resolved,
  fixed links kept as bodies, unreadable meshes left out with a warning); links
  without mass get a negligible one (1e-5 kg), which MuJoCo requires of moving bodies,
  and collision shapes go to geom group 3, hidden from the renderer;
- an MJCF file (root element ``<mujoco>``), a robot or a whole scene, loaded with
  ``mujoco.MjSpec.from_file`` (which resolves ``<include>``, defaults and asset paths
  relative to the file) and otherwise kept as it is;
- a ``mujoco.MjSpec``, compiled from a copy, as an MJCF file would be;
- a ``mujoco.MjModel``, used as it is: the very object, with nothing added.

For the first three, :func:`add_scenery` then adds what rendering needs and the
model lacks (see there).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeAlias

import mujoco
import numpy as np

from ..errors import InvalidInputError
from .urdf import prepare_urdf

__all__ = ["LoadedModel", "Source", "add_scenery", "load_model", "unique_name"]

#: What :class:`~chester_qp.Robot` loads.
Source: TypeAlias = str | Path | mujoco.MjModel | mujoco.MjSpec

# Visual geoms of a URDF come in as group 1; collision shapes as group 0. Collision
# shapes are kept for distance queries but hidden from the renderer.
_COLLISION_GROUP = 3
_VIRTUAL_MASS = 1e-5
# MuJoCo's smallest positive mass or inertia (mjMINVAL).
_MIN_INERTIA = 1e-15
#: Prefix of every element chester_qp adds to a model, so that it meets none of the
#: model's own names.
PREFIX = "chester_qp_"


@dataclass
class LoadedModel:
    """A compiled model and where it came from.

    Attributes
    ----------
    model
        The MuJoCo model.
    kind
        ``"urdf"``, ``"mjcf"``, ``"mjspec"`` or ``"mjmodel"``.
    path
        The source file, or ``None``.
    spec
        The specification ``model`` was compiled from (``None`` for an ``MjModel``).
    floating_base
        Whether a free joint was added at the URDF's root link.
    added
        The elements added for rendering, by kind (``"floor"``, ``"texture"``,
        ``"material"``, ``"lights"``): their names.
    """

    model: mujoco.MjModel
    kind: str
    path: Path | None = None
    spec: mujoco.MjSpec | None = None
    floating_base: bool = False
    added: dict[str, list[str]] = field(default_factory=dict)


def unique_name(base: str, taken: Iterable[str]) -> str:
    """``base`` if it is not in ``taken``, else ``base_1``, ``base_2``, ... (the first free)."""
    taken = set(taken)
    if base not in taken:
        return base
    n = 1
    while f"{base}_{n}" in taken:
        n += 1
    return f"{base}_{n}"


def _file_kind(path: Path) -> str:
    """``"urdf"`` or ``"mjcf"``, from the root element of the file."""
    import xml.etree.ElementTree as ET

    if path.suffix.lower() == ".xacro":
        raise InvalidInputError(
            f"{path}: xacro files are macros; expand it to a URDF first "
            "(xacro model.urdf.xacro > model.urdf) and load that"
        )
    try:
        for _, element in ET.iterparse(path, events=("start",)):
            tag = element.tag
            break
        else:  # pragma: no cover - ET raises on an empty document
            tag = ""
    except ET.ParseError as error:
        raise InvalidInputError(f"{path}: not a well-formed XML file ({error})") from None
    kinds = {"robot": "urdf", "mujoco": "mjcf"}
    if tag not in kinds:
        raise InvalidInputError(
            f"{path}: unknown robot description with root element <{tag}>; valid "
            "choices: a URDF (<robot>) or an MJCF file (<mujoco>)"
        )
    return kinds[tag]


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as error:
        raise InvalidInputError(f"{what}: MuJoCo cannot compile it: {error}") from None


def _inertia_refused(body: mujoco.MjsBody, balance: bool) -> bool:
    """Whether MuJoCo refuses a body's inertia: not positive definite, or (unless the
    compiler balances it) principal moments A, B, C with A + B < C."""
    full = np.asarray(body.fullinertia, dtype=float)
    if np.isnan(full[0]):
        moments = np.asarray(body.inertia, dtype=float)
    else:
        xx, yy, zz, xy, xz, yz = full
        moments = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    if np.any(moments <= _MIN_INERTIA):
        return True
    a, b, c = np.sort(moments)
    return not balance and a + b < c


def _repair_inertias(spec: mujoco.MjSpec, path: Path) -> None:
    """Make every link inertia MuJoCo would refuse isotropic, keeping its trace.

    URDFs in use carry such inertias (singular ones on virtual links, moments that
    break the triangle inequality); kinematics never depend on them, so loading
    should not stop there.
    """
    refused = []
    for body in spec.bodies:
        if body.name == "world" or not body.explicitinertial:
            continue
        if _inertia_refused(body, bool(spec.compiler.balanceinertia)):
            full = np.asarray(body.fullinertia, dtype=float)
            trace = float(np.sum(body.inertia if np.isnan(full[0]) else full[:3]))
            moment = trace / 3 if trace > 3 * _MIN_INERTIA else _VIRTUAL_MASS * 1e-3
            body.fullinertia = [np.nan, 0, 0, 0, 0, 0]
            body.inertia = [moment] * 3
            refused.append(body.name)
    if refused:
        warnings.warn(
            f"{path.name}: the inertias of links {refused} are not valid inertias (not "
            "positive definite, or principal moments with A + B < C), which MuJoCo "
            "refuses; each is replaced by an isotropic one of the same trace (kinematics "
            "are unchanged; those links' dynamics are approximate)",
            stacklevel=5,
        )


def _urdf_spec(path: Path, package_dirs: Sequence[Path], floating_base: bool) -> mujoco.MjSpec:
    prepared = prepare_urdf(path, package_dirs)
    try:
        spec = mujoco.MjSpec.from_string(prepared.text)
    except ValueError as error:
        raise InvalidInputError(f"{path}: MuJoCo cannot read it: {error}") from None
    for body in spec.bodies:
        # MuJoCo refuses moving bodies without mass; the virtual links of the
        # world and base chain get a negligible one.
        if body.name != "world" and body.mass <= 0.0:
            body.mass = _VIRTUAL_MASS
            body.inertia = [_VIRTUAL_MASS * 1e-3] * 3
            body.fullinertia = [np.nan, 0, 0, 0, 0, 0]
            body.explicitinertial = True
    _repair_inertias(spec, path)
    for geom in spec.geoms:
        if geom.contype != 0 or geom.conaffinity != 0:
            geom.group = _COLLISION_GROUP
    if floating_base:
        if prepared.root_link == "world":
            raise InvalidInputError(
                f"{path}: floating_base=True needs a root link other than 'world'; this "
                "URDF fixes its robot to the world through its 'world' link"
            )
        root = spec.body(prepared.root_link)
        joints = [joint.name for joint in spec.joints]
        root.add_freejoint(name=unique_name("root_joint", joints))
    return spec


def _is_ground(geom: mujoco.MjsGeom) -> bool:
    return geom.type in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD)


def add_scenery(spec: mujoco.MjSpec, floor_height: float | None) -> dict[str, list[str]]:
    """Add to ``spec`` what rendering needs and the model lacks; the names added.

    - A floor (a checkered plane at ``floor_height``, colliding with nothing), unless
      ``floor_height`` is ``None`` or the model has a ground of its own (a plane or
      height-field geom anywhere). The geom is named ``"floor"`` if no geom of the
      model has that name, else ``"chester_qp_floor"``; its texture and material are
      ``"chester_qp_grid"`` and ``"chester_qp_floor"``.
    - Two lights, ``"chester_qp_sun"`` (directional, from above) and
      ``"chester_qp_fill"``, unless the model has lights of its own.
    - A dim headlight, unless the model sets its own (the scene's lights do the work;
      a bright one washes the pale floor out), 1024-pixel shadows unless the model sets
      their size, and an offscreen buffer of at least 1280 x 720 pixels.

    Every name added is made unique among the model's names of its kind (a ``_1``
    suffix, ...) should the model already use it.
    """
    defaults = mujoco.MjSpec().visual
    added: dict[str, list[str]] = {}
    if floor_height is not None and not any(_is_ground(g) for g in spec.geoms):
        texture = unique_name(PREFIX + "grid", (t.name for t in spec.textures))
        material = unique_name(PREFIX + "floor", (m.name for m in spec.materials))
        geoms = [g.name for g in spec.geoms]
        floor = "floor" if "floor" not in geoms else unique_name(PREFIX + "floor", geoms)
        spec.add_texture(
            name=texture,
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            rgb1=[0.82, 0.86, 0.9],
            rgb2=[0.7, 0.75, 0.8],
            width=512,
            height=512,
        )
        spec.add_material(name=material, textures=["", texture], texrepeat=[8, 8], reflectance=0.1)
        spec.worldbody.add_geom(
            name=floor,
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 0.05],
            pos=[0, 0, floor_height],
            material=material,
            contype=0,
            conaffinity=0,
        )
        added.update(floor=[floor], texture=[texture], material=[material])
    if not spec.lights:
        taken = [light.name for light in spec.lights]
        sun = unique_name(PREFIX + "sun", taken)
        fill = unique_name(PREFIX + "fill", taken)
        spec.worldbody.add_light(
            name=sun,
            pos=[0, 0, 4],
            dir=[0, 0.3, -1],
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        )
        spec.worldbody.add_light(name=fill, pos=[2, -2, 3], dir=[-1, 1, -1.5], diffuse=[0.4] * 3)
        added["lights"] = [sun, fill]
    headlight, default = spec.visual.headlight, defaults.headlight
    if all(
        np.array_equal(getattr(headlight, key), getattr(default, key))
        for key in ("ambient", "diffuse", "specular")
    ):
        headlight.ambient = [0.1, 0.1, 0.1]
        headlight.diffuse = [0.1, 0.1, 0.1]
        headlight.specular = [0.05, 0.05, 0.05]
    if spec.visual.quality.shadowsize == defaults.quality.shadowsize:
        spec.visual.quality.shadowsize = 1024
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 1280)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, 720)
    return added


def load_model(
    source: Source,
    floor_height: float | None = 0.0,
    package_dirs: Sequence[str | Path] = (),
    floating_base: bool = False,
) -> LoadedModel:
    """Compile ``source`` (see the module) into a MuJoCo model.

    Parameters
    ----------
    source
        A URDF or MJCF file, a ``mujoco.MjSpec`` or a ``mujoco.MjModel``.
    floor_height
        Height of the floor :func:`add_scenery` adds, or ``None`` for none.
    package_dirs
        Where ``package://`` meshes of a URDF are looked for (see
        :func:`~chester_qp.model.urdf.resolve_mesh`).
    floating_base
        URDF only: add a free joint (named ``"root_joint"``, as pinocchio names its
        free flyer) at the root link, for robots whose URDF leaves the base unattached.
    """
    if isinstance(source, mujoco.MjModel):
        if floating_base:
            raise InvalidInputError(
                "floating_base=True applies to a URDF; an MjModel is used as it is"
            )
        return LoadedModel(source, "mjmodel")
    if isinstance(source, mujoco.MjSpec):
        kind, path, spec = "mjspec", None, source.copy()
    elif isinstance(source, (str, Path)):
        path = Path(source)
        if not path.is_file():
            raise InvalidInputError(f"robot description {str(path)!r} does not exist")
        kind = _file_kind(path)
        if kind == "urdf":
            spec = _urdf_spec(path, [Path(d) for d in package_dirs], floating_base)
        else:
            try:
                spec = mujoco.MjSpec.from_file(str(path))
            except ValueError as error:
                raise InvalidInputError(f"{path}: MuJoCo cannot read it: {error}") from None
    else:
        raise InvalidInputError(
            f"robot source must be a URDF or MJCF file path, a mujoco.MjSpec or a "
            f"mujoco.MjModel; got {type(source).__name__}"
        )
    if floating_base and kind != "urdf":
        raise InvalidInputError(
            f"floating_base=True applies to a URDF; an MJCF model ({path or 'MjSpec'}) "
            "has a free joint where it says so (<freejoint/>)"
        )
    added = add_scenery(spec, floor_height)
    model = _compile(spec, str(path) if path is not None else "the MjSpec")
    return LoadedModel(model, kind, path, spec, floating_base, added)
