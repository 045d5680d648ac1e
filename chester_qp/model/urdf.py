"""A URDF file as users have it, turned into the text MuJoCo's URDF importer reads.

MuJoCo's importer reads plain file names, fuses links on fixed joints into their
parents and drops visuals unless told otherwise, and stops at the first mesh it cannot
decode. :func:`prepare_urdf` reads the user's file (never writing next to it) and
returns a text in which

- every mesh file name is an absolute path: ``package://NAME/rest`` is looked up in the
  ``package_dirs`` given (``DIR/NAME/rest``, or ``DIR/rest`` for a ``DIR`` named
  ``NAME``), then in the file's own folder and each of its parents (a parent named
  ``NAME``, or holding a folder ``NAME``); ``file://`` and relative names are taken
  relative to the file's folder;
- the ``<mujoco><compiler>`` element asks for ``fusestatic="false"`` (links on fixed
  joints stay bodies, so that ``tool0``, feet and ``trunk`` remain frames),
  ``discardvisual="false"`` (visuals are drawn) and ``strippath="false"`` (the paths
  above are used as they are); its other settings are kept;
- visual and collision meshes that cannot be found, or are in a format MuJoCo cannot
  decode (COLLADA ``.dae``, for instance), are left out with one warning per kind
  naming the files.

Joint types need no work: MuJoCo reads ``continuous`` as an unlimited hinge, and the
joints may be listed in any order.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco

from ..errors import InvalidInputError

__all__ = ["PreparedUrdf", "prepare_urdf", "resolve_mesh"]

# Formats MuJoCo decodes itself; other extensions are tried once on a tiny model.
_READABLE = {".stl", ".obj", ".msh"}
# The compiler settings chester_qp needs, whatever the file asks for.
_COMPILER = {"fusestatic": "false", "discardvisual": "false", "strippath": "false"}


@dataclass(frozen=True)
class PreparedUrdf:
    """A URDF ready for ``mujoco.MjSpec.from_string``.

    Attributes
    ----------
    text
        The URDF text, with absolute mesh paths and chester_qp's compiler settings.
    root_link
        Name of the link that is no joint's child (the tree's root).
    dropped
        The mesh files left out, by kind (``"visual"``, ``"collision"``).
    """

    text: str
    root_link: str
    dropped: dict[str, list[str]]


def resolve_mesh(
    filename: str, folder: Path, package_dirs: Sequence[Path] = (), meshdir: str | None = None
) -> Path | None:
    """The file a URDF mesh name refers to, or ``None`` if it is nowhere to be found.

    Parameters
    ----------
    filename
        The ``filename`` attribute: ``package://NAME/rest``, ``file://path``, an
        absolute path or a path relative to the URDF's folder.
    folder
        The URDF file's folder.
    package_dirs
        Folders that hold packages (``DIR/NAME``) or are packages (named ``NAME``),
        searched before the URDF's own folder and its parents.
    meshdir
        The ``meshdir`` of the URDF's ``<mujoco><compiler>``, if any: MuJoCo users
        often keep ``package://`` names and point ``meshdir`` at the meshes, so the
        file's base name is also looked for there.
    """
    candidates: list[Path] = []
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        for directory in package_dirs:
            directory = Path(directory)
            candidates.append(directory / package / rest)
            if directory.name == package:
                candidates.append(directory / rest)
        for parent in (folder, *folder.parents):
            if parent.name == package:
                candidates.append(parent / rest)
            candidates.append(parent / package / rest)
    else:
        path = Path(filename[len("file://") :] if filename.startswith("file://") else filename)
        candidates.append(path if path.is_absolute() else folder / path)
    if meshdir is not None:
        candidates.append(folder / meshdir / Path(filename).name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    return None


def _mujoco_reads(path: Path, verdicts: dict[str, bool]) -> bool:
    """Whether MuJoCo decodes the mesh format of ``path`` (tried once per extension)."""
    extension = path.suffix.lower()
    if extension in _READABLE:
        return True
    if extension not in verdicts:
        probe = mujoco.MjSpec()
        probe.add_mesh(name="probe", file=str(path))
        probe.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="probe")
        try:
            probe.compile()
            verdicts[extension] = True
        except Exception:  # MuJoCo reports an unknown format as a plain ValueError
            verdicts[extension] = False
    return verdicts[extension]


def _root_link(robot: ET.Element, path: Path) -> str:
    links = [link.get("name", "") for link in robot.findall("link")]
    children = {child.get("link") for child in robot.iterfind("joint/child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise InvalidInputError(
            f"{path}: a URDF needs exactly one root link (a link that is no joint's "
            f"child); found {roots or 'none'}"
        )
    return roots[0]


def _warn_dropped(path: Path, kind: str, missing: list[str], undecoded: list[str]) -> None:
    consequence = (
        "the robot is drawn without them"
        if kind == "visual"
        else "the MuJoCo model lacks those collision shapes"
    )
    parts = []
    if undecoded:
        parts.append(f"in a format MuJoCo does not decode: {', '.join(sorted(set(undecoded)))}")
    if missing:
        parts.append(
            f"not found: {', '.join(sorted(set(missing)))} (package:// files are looked "
            "for in Robot(..., package_dirs=[...]), then in the file's own folder and its "
            "parents)"
        )
    warnings.warn(
        f"{path.name}: {kind} meshes left out, so {consequence} (kinematics and inertias "
        f"are unchanged); {'; '.join(parts)}",
        stacklevel=6,
    )


def prepare_urdf(path: Path, package_dirs: Sequence[Path] = ()) -> PreparedUrdf:
    """Read the URDF at ``path`` into the text MuJoCo should import (see the module).

    Raises
    ------
    InvalidInputError
        The file is no well-formed URDF (not XML, no ``<robot>`` root, no single root
        link).
    """
    try:
        robot = ET.parse(path).getroot()
    except ET.ParseError as error:
        raise InvalidInputError(f"{path}: not a well-formed XML file ({error})") from None
    if robot.tag != "robot":
        raise InvalidInputError(f"{path}: a URDF's root element is <robot>, not <{robot.tag}>")
    root_link = _root_link(robot, path)

    extension = robot.find("mujoco")
    if extension is None:
        extension = ET.Element("mujoco")
        robot.insert(0, extension)
    compiler = extension.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(extension, "compiler")
    meshdir = compiler.get("meshdir")
    for key, value in _COMPILER.items():
        compiler.set(key, value)

    folder = path.resolve().parent
    verdicts: dict[str, bool] = {}
    missing: dict[str, list[str]] = {"visual": [], "collision": []}
    undecoded: dict[str, list[str]] = {"visual": [], "collision": []}
    for link in robot.findall("link"):
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                filename = mesh.get("filename", "")
                found = resolve_mesh(filename, folder, package_dirs, meshdir)
                if found is None:
                    missing[kind].append(filename)
                elif not _mujoco_reads(found, verdicts):
                    undecoded[kind].append(filename)
                else:
                    mesh.set("filename", str(found))
                    continue
                link.remove(element)
    for kind in ("visual", "collision"):
        if missing[kind] or undecoded[kind]:
            _warn_dropped(path, kind, missing[kind], undecoded[kind])
    dropped = {kind: missing[kind] + undecoded[kind] for kind in missing}
    return PreparedUrdf(ET.tostring(robot, encoding="unicode"), root_link, dropped)
