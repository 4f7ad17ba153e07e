"""OBJECT.urdf: a :class:`~vision_artic.export.urdf_model.UrdfModel` as URDF XML
(``xml.etree.ElementTree``), written atomically.

Each joint's ``origin`` is ``xyz`` (metres) and ``rpy`` (radians, fixed axes x, y, z:
R = Rz(yaw) Ry(pitch) Rx(roll)), numbers written in full precision. Every part link has
a box visual and a placeholder inertial: a solid box of :data:`DENSITY_KG_M3` (at least
:data:`MIN_MASS_KG`), not the object's mass; revolute and prismatic limits carry
placeholder ``effort`` and ``velocity``; a joint coupled to another (a screw's advance)
carries ``<mimic joint multiplier offset>``. A joint's note (an approximation) is written
as an XML comment before it, notes about the whole model (left-out loop links) after
the header comment.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic import __version__
from vision_artic.core.urdf_types import UrdfJoint, UrdfLink, UrdfModel
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import write_text_atomic

#: Density of the placeholder inertia, kg/m^3 (wood).
DENSITY_KG_M3 = 500.0
#: Smallest placeholder mass, kg.
MIN_MASS_KG = 0.1
#: Placeholder joint effort (N m or N) and velocity (rad/s or m/s) limits.
EFFORT_LIMIT = 10.0
VELOCITY_LIMIT = 1.0

_HEADER = (
    "Exported by vision-artic {version} from {source}. Link frames are the part frames "
    "(each part's lowest-id marker's frame, as in MODEL.json); metres, radians. A revolute "
    "joint <parent>__<child> turns a frame link <child>_hinge on the hinge axis (its z), "
    "which a fixed joint ties to the part; a helical link adds a prismatic joint whose <mimic> "
    "multiplier is its pitch (m/rad); a spherical link is three revolute joints through its "
    "centre (intrinsic x-y-z angles of its turn). Revolute and prismatic values are the MODEL.json "
    "latent values, limits the observed range. Masses and inertias are placeholders (solid "
    "boxes of {density:g} kg/m^3, at least {mass:g} kg), as are the limits' effort and "
    "velocity: none of them was measured.")


def urdf_xml(urdf: UrdfModel) -> str:
    """The URDF document of ``urdf`` (a string, XML declaration included)."""
    robot = ET.Element("robot", name=urdf.name)
    robot.append(ET.Comment(_comment(_HEADER.format(
        version=__version__, source=urdf.source or "a model", density=DENSITY_KG_M3,
        mass=MIN_MASS_KG))))
    notes = {j.note for j in urdf.joints}
    for note in urdf.notes:
        if note not in notes:
            robot.append(ET.Comment(_comment(note)))
    for link in urdf.links:
        robot.append(_link(link))
    for joint in urdf.joints:
        if joint.note:
            robot.append(ET.Comment(_comment(joint.note)))
        robot.append(_joint(joint))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(path: str | os.PathLike, urdf: UrdfModel) -> None:
    """Write ``urdf`` as a URDF file, atomically; VisionArticError naming ``path`` when it
    cannot be written."""
    if Path(path).is_dir():
        raise VisionArticError(f"{path}: is a directory; give the URDF file to write")
    try:
        write_text_atomic(path, urdf_xml(urdf))
    except OSError as exc:
        raise VisionArticError(f"{path}: cannot write the URDF ({exc.strerror})") from None


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _comment(text: str) -> str:
    """Comment text XML accepts (no ``--``), padded by spaces."""
    while "--" in text:
        text = text.replace("--", "- -")
    return f" {text} "


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    with warnings.catch_warnings():  # at pitch +-90 deg the angles still give the rotation
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")
    ET.SubElement(parent, "origin", xyz=_vec(T[:3, 3]), rpy=_vec(rpy))


def _link(link: UrdfLink) -> ET.Element:
    el = ET.Element("link", name=link.name)
    if link.box_size is None:
        return el
    box = np.eye(4)
    box[:3, 3] = link.box_center
    visual = ET.SubElement(el, "visual")
    _origin(visual, box)
    ET.SubElement(ET.SubElement(visual, "geometry"), "box", size=_vec(link.box_size))
    inertial = ET.SubElement(el, "inertial")
    _origin(inertial, box)
    sx, sy, sz = link.box_size
    mass = max(MIN_MASS_KG, DENSITY_KG_M3 * sx * sy * sz)
    ET.SubElement(inertial, "mass", value=_num(mass))
    ET.SubElement(inertial, "inertia", ixx=_num(mass * (sy**2 + sz**2) / 12),
                  iyy=_num(mass * (sx**2 + sz**2) / 12), izz=_num(mass * (sx**2 + sy**2) / 12),
                  ixy="0", ixz="0", iyz="0")
    return el


def _joint(joint: UrdfJoint) -> ET.Element:
    el = ET.Element("joint", name=joint.name, type=joint.type)
    ET.SubElement(el, "parent", link=joint.parent)
    ET.SubElement(el, "child", link=joint.child)
    _origin(el, joint.origin)
    if joint.axis is not None:
        ET.SubElement(el, "axis", xyz=_vec(joint.axis / np.linalg.norm(joint.axis)))
    if joint.mimic is not None:
        other, multiplier, offset = joint.mimic
        ET.SubElement(el, "mimic", joint=other, multiplier=_num(multiplier),
                      offset=_num(offset))
    if joint.limits is not None:
        ET.SubElement(el, "limit", lower=_num(joint.limits[0]), upper=_num(joint.limits[1]),
                      effort=_num(EFFORT_LIMIT), velocity=_num(VELOCITY_LIMIT))
    return el
