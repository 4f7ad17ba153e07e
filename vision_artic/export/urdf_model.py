"""A KinematicModel as URDF links and joints (the data :mod:`vision_artic.io.urdf` writes).

- Links: one per part, named by the part id, its frame the part frame (the part's
  lowest-id marker's frame, as in MODEL.json; ``camera`` for a static camera). Each
  carries a box: the part frame's origin and the point of its hinge axis nearest to it
  (for a part on a revolute joint), padded by :data:`BOX_PAD_M`, at least
  :data:`MIN_BOX_M` (a marker-sized square in the marker plane).
- Joints ``<parent>__<child>``: rotational -> ``revolute``, prismatic -> ``prismatic``,
  rigid -> ``fixed``; a link URDF cannot express (LLE/GP) becomes the joint
  :func:`vision_artic.export.approximate.approximate_link` chooses (revolute, prismatic,
  planar, or fixed at the median configuration), with a note.
- URDF turns a revolute joint's child about an axis through the child link's origin,
  and a part frame is rarely on its hinge: the revolute joint ``<parent>__<child>`` ends
  in a frame link ``<child>_hinge`` (origin on the axis, z = the axis, x towards the
  part's origin at q = 0, the model's ``parent_T_hinge``) and a fixed joint
  ``<child>_hinge__<child>`` carries the part (``hinge_T_child``). A revolute or
  prismatic joint exported as such takes the MODEL.json latent value (radians, metres),
  its limits the observed range.
- A link that closes a loop (``Link.loop``) has no place in URDF's tree: it is left out,
  with a note (the URDF then moves the loop's parts independently).

The forward kinematics of the result reproduce the model's ``root_T_part`` for every
configuration of its revolute, prismatic and fixed links.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from vision_artic.export.approximate import approximate_link
from vision_artic.export.planar import PlanarJoint
from vision_artic.learning.kinematics import KinematicModel, Link
from vision_artic.learning.models.base import LinkModel

log = logging.getLogger(__name__)

#: Smallest box side per axis of the part frame (x, y, z), metres.
MIN_BOX_M = np.array([0.05, 0.05, 0.02])
#: Padding of a part's box around its points, metres.
BOX_PAD_M = 0.01


@dataclass(frozen=True)
class UrdfLink:
    """One URDF link.

    Attributes
    ----------
    name : str
        A part id, or ``<child>_hinge`` for a revolute joint's frame link.
    box_center, box_size : ndarray of shape (3,) or None
        The visual box, axis-aligned in the link frame (metres); None for a frame link
        (no visual, no inertia).
    """

    name: str
    box_center: np.ndarray | None = None
    box_size: np.ndarray | None = None


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint.

    Attributes
    ----------
    name, type, parent, child : str
        ``type`` one of fixed, revolute, prismatic, planar.
    origin : ndarray of shape (4, 4)
        ``parent_T_joint``: the joint frame in the parent link's frame (metres); the
        child link's frame is the joint frame moved by the joint value.
    axis : ndarray of shape (3,) or None
        Unit axis in the joint frame (rotation / sliding direction / plane normal).
    limits : (float, float) or None
        Lower and upper joint value (radians or metres).
    source : LinkModel or PlanarJoint or None
        The model whose ``project`` maps ``parent_T_child`` poses of the link to this
        joint's value (the link's own model when exported as such, the fitted
        approximation otherwise); None for fixed joints.
    note : str or None
        Why the joint is what it is, when it is not the link's own type.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray | None = None
    limits: tuple[float, float] | None = None
    source: LinkModel | PlanarJoint | None = None
    note: str | None = None


@dataclass
class UrdfModel:
    """Links and joints of one URDF robot, parents before children; ``notes``: every
    approximation or omission, one line each (each also logged as a warning)."""

    name: str
    links: list[UrdfLink]
    joints: list[UrdfJoint]
    notes: list[str] = field(default_factory=list)
    source: str = ""


def urdf_model(model: KinematicModel, name: str) -> UrdfModel:
    """The URDF links and joints of ``model`` (see the module docstring); robot ``name``."""
    order, notes = _tree_links(model)
    joints: list[UrdfJoint] = []
    for lk in order:
        new = _link_joints(lk)
        joints += new
        notes += [j.note for j in new if j.note]
    for note in notes:
        log.warning("%s", note)
    attach = {j.child: _attachment(j) for j in joints if j.type == "revolute"}
    links = []
    for part in [model.root] + [lk.child for lk in order]:
        links.append(_part_link(part, attach.get(f"{part}_hinge")))
        if f"{part}_hinge" in attach:
            links.append(UrdfLink(f"{part}_hinge"))
    return UrdfModel(name, links, joints, notes, model.source)


def _tree_links(model: KinematicModel) -> tuple[list[Link], list[str]]:
    """The links of the tree, breadth-first from the root, and a note per loop link left
    out."""
    children, notes = defaultdict(list), []
    for lk in model.links:
        if lk.loop:
            notes.append(f"{lk.parent}-{lk.child}: {lk.type} link closes a loop; a URDF is "
                         "a tree: left out")
        else:
            children[lk.parent].append(lk)
    order, queue = [], [model.root]
    while queue:
        for lk in children.pop(queue.pop(0), []):
            order.append(lk)
            queue.append(lk.child)
    notes += [f"{lk.parent}-{lk.child}: {lk.type} link not connected to the root "
              f"{model.root}: left out" for lks in children.values() for lk in lks]
    return order, notes


def _link_joints(lk: Link) -> list[UrdfJoint]:
    """The joints of one tree link (two for a revolute one: the hinge, then the part)."""
    name = f"{lk.parent}__{lk.child}"
    if lk.type == "rigid":
        return [UrdfJoint(name, "fixed", lk.parent, lk.child, lk.model.parent_T_child_)]
    if lk.type == "rotational":
        return _revolute(name, lk.parent, lk.child, lk.model)
    if lk.type == "prismatic":
        return [_prismatic(name, lk.parent, lk.child, lk.model)]
    a = approximate_link(lk)
    if a.joint_type == "revolute":
        return _revolute(name, lk.parent, lk.child, a.model, a.note)
    if a.joint_type == "prismatic":
        return [_prismatic(name, lk.parent, lk.child, a.model, a.note)]
    if a.joint_type == "planar":
        return [UrdfJoint(name, "planar", lk.parent, lk.child, a.model.parent_T_joint,
                          axis=a.model.axis, source=a.model, note=a.note)]
    return [UrdfJoint(name, "fixed", lk.parent, lk.child, a.parent_T_child, note=a.note)]


def _revolute(name: str, parent: str, child: str, m: LinkModel, note: str | None = None
              ) -> list[UrdfJoint]:
    lo, hi = m.latent_range_[0]
    hinge = f"{child}_hinge"
    return [UrdfJoint(name, "revolute", parent, hinge, m.parent_T_hinge_,
                      axis=np.array([0.0, 0.0, 1.0]), limits=(float(lo), float(hi)), source=m,
                      note=note),
            UrdfJoint(f"{hinge}__{child}", "fixed", hinge, child, m.hinge_T_child_)]


def _prismatic(name: str, parent: str, child: str, m: LinkModel, note: str | None = None
               ) -> UrdfJoint:
    lo, hi = m.latent_range_[0]
    T0 = m.parent_T_zero_
    return UrdfJoint(name, "prismatic", parent, child, T0, axis=T0[:3, :3].T @ m.axis_,
                     limits=(float(lo), float(hi)), source=m, note=note)


def _attachment(hinge_joint: UrdfJoint) -> np.ndarray:
    """The point of a revolute joint's axis nearest to its part's origin, in the part
    frame (metres)."""
    m = hinge_joint.source
    hinge_T_child = m.hinge_T_child_
    child_T_hinge = np.linalg.inv(hinge_T_child)
    return child_T_hinge[:3, :3] @ np.array([0.0, 0.0, hinge_T_child[2, 3]]) + child_T_hinge[:3, 3]


def _part_link(part: str, attachment: np.ndarray | None) -> UrdfLink:
    points = np.zeros((1, 3)) if attachment is None else np.vstack([np.zeros(3), attachment])
    lo, hi = points.min(axis=0), points.max(axis=0)
    return UrdfLink(part, (lo + hi) / 2, np.maximum(hi - lo + 2 * BOX_PAD_M, MIN_BOX_M))
